"""Percolation across periodic faces: analytic lattices, a supercell brute force, and the percolation time."""

import networkx as nx
import numpy as np
import pytest

import gelnet
from gelnet.topology import contact_network, percolation_dimension, percolation_time
from helpers import lattice


@pytest.mark.parametrize("n_axes", [1, 2, 3])
def test_simple_cubic_lines_sheets_and_crystals(n_axes):
    assert percolation_dimension(contact_network(lattice(n_axes), delta=0.01)) == n_axes


def test_a_finite_cluster_and_open_boundaries_do_not_percolate():
    f = lattice(3)
    # remove one plane: the crystal no longer closes along x
    keep = f.positions[:, 0] < f.positions[:, 0].max() - 0.5
    assert percolation_dimension(contact_network(f.select(keep), delta=0.01)) == 2
    open_box = gelnet.Box(10, 10, 10, periodic=(False, False, False))
    assert percolation_dimension(contact_network(f.replace(box=open_box), delta=0.01)) == 0


def test_tilted_box_chain():
    # a chain along the tilted box vector a2 = (xy Ly, Ly, 0) wraps once along y
    L, xy = 10.0, 0.3
    k = np.arange(5)[:, None]
    pos = k * np.array([xy * L, L, 0.0]) / 5 - np.array([0, L / 2 - 1, 0])
    step = np.linalg.norm([xy * L / 5, L / 5, 0])
    f = gelnet.Frame(pos, step / 2, gelnet.Box(L, L, L, xy=xy))
    assert percolation_dimension(contact_network(f, delta=0.01)) == 1


def _merges_along(frame, axis, delta):
    """Brute force: double the box along ``axis``; the largest cluster wraps along it iff its copy joins its image."""
    box = frame.box
    vec = box.matrix[:, axis]
    pos = np.concatenate([frame.positions, frame.positions + vec])
    lengths = [box.Lx, box.Ly, box.Lz]
    lengths[axis] *= 2
    # positions stay inside the doubled box when the box is shifted by half the added vector
    big = gelnet.Box(*lengths, xy=box.xy * (box.Ly / lengths[1]) if axis == 1 else box.xy,
                     xz=box.xz * (box.Lz / lengths[2]) if axis == 2 else box.xz,
                     yz=box.yz * (box.Lz / lengths[2]) if axis == 2 else box.yz)
    pos = pos - vec / 2
    sup = gelnet.Frame(pos, np.concatenate([frame.radii, frame.radii]), big)
    n = frame.n_particles
    g = nx.Graph()
    net = contact_network(frame, delta=delta)
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(net.i.tolist(), net.j.tolist()))
    lcc = max(nx.connected_components(g), key=len)
    s = contact_network(sup, delta=delta)
    G = nx.Graph()
    G.add_nodes_from(range(2 * n))
    G.add_edges_from(zip(s.i.tolist(), s.j.tolist()))
    node = next(iter(lcc))
    return nx.has_path(G, node, node + n)


@pytest.mark.filterwarnings("ignore::gelnet.errors.OverlapWarning")  # random centres overlap
@pytest.mark.parametrize("phi", [0.05, 0.12, 0.15, 0.3])
def test_against_supercell_brute_force(rng, phi):
    L, a = 12.0, 1.0
    n = int(phi * L**3 / (4 / 3 * np.pi * a**3))
    pos = rng.uniform(-L / 2, L / 2, size=(n, 3))
    f = gelnet.Frame(pos, a, gelnet.Box(L, L, L))
    delta = 0.6
    dim = percolation_dimension(contact_network(f, delta=delta))
    merges = [_merges_along(f, ax, delta) for ax in range(3)]
    assert (dim == 0) == (not any(merges))
    if dim == 3:
        assert all(merges)


def test_percolation_time_first_and_stable(tmp_path):
    sc = lattice(3)
    line = lattice(1)
    scattered = sc.replace(positions=sc.positions * 1.5 % 10 - 5)  # no contacts
    broken = sc.select(sc.positions[:, 0] < sc.positions[:, 0].max() - 0.5)
    seq = [scattered, line, sc, broken, sc, sc]
    frames = [f.replace(time=10.0 * k + 5.0) for k, f in enumerate(seq)]
    p = percolation_time(frames, delta=0.01)
    assert p.origin == 5.0 and p.time == 20.0 and p.stable_time == 40.0
    assert p.table["dimension"].tolist() == [0, 1, 3, 2, 3, 3]
    assert p.age(45.0) == pytest.approx(2.0)
    p2 = percolation_time(frames, delta=0.01, origin=0.0, stop=4)
    assert p2.time == 25.0 and np.isnan(p2.stable_time)
    none = percolation_time(frames[:2], delta=0.01)
    assert not none.found and np.isnan(none.age(100.0))


def test_percolation_time_of_the_demo_gel_file():
    p = percolation_time(gelnet.datasets.demo_gel(as_path=True))
    assert p.found and p.time == 0.0 and len(p.table) == 1


def test_percolation_time_needs_increasing_times():
    from gelnet.errors import InvalidInputError
    from gelnet.topology import percolation_time

    pos = [[-9 + 2 * k, 0, 0] for k in range(10)]
    f = gelnet.Frame(pos, 1.0, gelnet.Box(20, 20, 20))
    frames = [f.replace(time=0.0) for _ in range(3)]  # no logged times
    with pytest.raises(InvalidInputError, match="increasing times.*dt="):
        percolation_time(frames, delta=0.01)
    frames = [f.replace(time=t) for t in (0.0, 2.0, 1.0)]
    with pytest.raises(InvalidInputError, match="frame 2 has time 1 after 2"):
        percolation_time(frames, delta=0.01)
