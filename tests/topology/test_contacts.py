"""Contact network: the numba cell list against the O(N^2) reference in every box shape."""

import warnings

import networkx as nx
import numpy as np
import pytest

import gelnet
from gelnet.errors import BoxTooSmallError, EmptyNetworkError, InvalidInputError, OverlapWarning
from gelnet.topology import ContactNetwork, contact_network

from helpers import BOXES, random_frame


def _pairs(net):
    return set(zip(net.i.tolist(), net.j.tolist()))


def _quiet(frame, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OverlapWarning)
        return contact_network(frame, **kw)


def assert_same_network(a, b):
    np.testing.assert_array_equal(a.i, b.i)
    np.testing.assert_array_equal(a.j, b.j)
    np.testing.assert_allclose(a.h, b.h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.vectors, b.vectors, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.kind, b.kind)


@pytest.mark.parametrize("ratio", [1.0, 2.0, 10.0])
def test_cell_list_equals_brute_force(any_box, rng, ratio):
    small = 0.5 if ratio < 10 else 0.12
    frame = random_frame(any_box, rng, n=500, ratio=ratio, small=small)
    delta = float(rng.uniform(0.02, 0.4))
    cell = _quiet(frame, delta=delta, method="cell")
    brute = _quiet(frame, delta=delta, method="brute")
    assert cell.n_bonds > 0
    assert_same_network(cell, brute)
    assert np.all(cell.i < cell.j)
    assert np.all(cell.h <= delta)


@pytest.mark.parametrize("name", ["cubic", "orthorhombic", "open"])
def test_kdtree_equals_cell_list(name, rng):
    frame = random_frame(BOXES[name](), rng, n=600)
    assert_same_network(_quiet(frame, delta=0.2, method="kdtree"), _quiet(frame, delta=0.2, method="cell"))


def test_kdtree_refuses_tilted_box(rng):
    frame = random_frame(BOXES["tilted"](), rng, n=50)
    with pytest.raises(InvalidInputError, match="kdtree"):
        _quiet(frame, method="kdtree")


def test_sorted_and_csr_consistent(rng):
    net = _quiet(random_frame(BOXES["tilted"](), rng, n=400), delta=0.3)
    order = np.lexsort((net.j, net.i))
    np.testing.assert_array_equal(order, np.arange(net.n_bonds))
    g = net.to_networkx()
    assert g.number_of_edges() == net.n_bonds and g.number_of_nodes() == net.n_particles
    for p in rng.choice(net.n_particles, 20, replace=False):
        nb = net.neighbors(p)
        assert list(nb) == sorted(g.neighbors(int(p)))
        for q, b in zip(nb, net.bond_index[net.indptr[p] : net.indptr[p + 1]]):
            assert {net.i[b], net.j[b]} == {p, q}
    np.testing.assert_array_equal(net.degree, [g.degree(k) for k in range(net.n_particles)])
    assert np.array_equal(net.bond_id(net.j, net.i), np.arange(net.n_bonds))


def test_dimer_gap_and_threshold():
    box = gelnet.Box.cube(20)
    for gap, bonded in [(0.0, True), (0.049, True), (0.05, True), (0.0501, False), (-0.3, True)]:
        f = gelnet.Frame([[0, 0, 0], [1.0 + 2.0 + gap, 0, 0]], [1.0, 2.0], box)
        net = contact_network(f, delta=0.05)
        assert net.n_bonds == int(bonded)
        if bonded:
            assert net.h[0] == pytest.approx(gap, abs=1e-12)
            assert net.kind[0] == "SL"


@pytest.mark.parametrize("name", ["cubic", "tilted", "sheared", "slab"])
def test_bonds_across_periodic_faces_are_kept(name):
    box = BOXES[name]()
    # two particles on opposite faces along a1, one lattice vector apart minus a small gap
    a1 = box.matrix[:, 0]
    p0 = box.cartesian([-0.5 + 1e-9, 0.1, 0.0])
    p1 = p0 + a1 * (1 - 2.02 / np.linalg.norm(a1))
    f = gelnet.Frame([p0, p1], [1.0, 1.0], box)
    net = contact_network(f, delta=0.05)
    assert net.n_bonds == 1
    assert net.h[0] == pytest.approx(0.02, abs=1e-9)
    np.testing.assert_allclose(np.abs(net.vectors[0]), np.abs(a1) * 2.02 / np.linalg.norm(a1), atol=1e-9)


def test_open_box_does_not_wrap():
    box = gelnet.Box(10, 10, 10, periodic=(False, False, False))
    f = gelnet.Frame([[-4.6, 0, 0], [4.6, 0, 0]], [0.5, 0.5], box)
    assert contact_network(f, delta=0.5).n_bonds == 0
    fp = gelnet.Frame([[-4.6, 0, 0], [4.6, 0, 0]], [0.5, 0.5], gelnet.Box.cube(10))
    assert contact_network(fp, delta=0.5).n_bonds == 1


def test_permutation_and_translation_invariance(rng):
    box = BOXES["tilted"]()
    frame = random_frame(box, rng, n=400)
    base = _quiet(frame, delta=0.2)
    perm = rng.permutation(frame.n_particles)
    shifted = box.wrap(frame.positions[perm] + rng.normal(size=3) * 7)
    other = _quiet(gelnet.Frame(shifted, frame.radii[perm], box), delta=0.2)
    inv = np.argsort(perm)  # new index -> old index is perm
    mapped = {tuple(sorted((perm[a], perm[b]))) for a, b in zip(other.i, other.j)}
    assert mapped == _pairs(base)
    assert inv.shape == perm.shape


def test_float32_positions_give_float64_gaps(rng):
    box = gelnet.Box.cube(16)
    frame = random_frame(box, rng, n=300)
    f32 = gelnet.Frame(frame.positions.astype(np.float32), frame.radii.astype(np.float32), box)
    net = _quiet(f32, delta=0.1)
    assert net.h.dtype == np.float64 and net.vectors.dtype == np.float64
    assert_same_network(net, _quiet(f32, delta=0.1, method="brute"))


def test_tiny_systems():
    box = gelnet.Box.cube(10)
    one = contact_network(gelnet.Frame([[0, 0, 0]], [1.0], box))
    assert one.n_bonds == 0 and one.n_particles == 1 and len(one.indptr) == 2
    with pytest.raises(EmptyNetworkError, match="empty frame"):
        contact_network(gelnet.Frame(np.zeros((0, 3)), np.zeros(0), box))


def test_box_too_small():
    f = gelnet.Frame([[0, 0, 0]], [2.0], gelnet.Box(20, 20, 7.9))
    with pytest.raises(BoxTooSmallError, match="axis 2"):
        contact_network(f, delta=0.05)
    # the same width is fine if that axis is open
    contact_network(gelnet.Frame([[0, 0, 0]], [2.0], gelnet.Box(20, 20, 7.9, periodic=(True, True, False))))
    # tilt shrinks the perpendicular width: Lx = 18 but width ~ 16.1 with xy = 0.5
    with pytest.raises(BoxTooSmallError, match="axis 0"):
        contact_network(gelnet.Frame([[0, 0, 0]], [4.0], gelnet.Box(18, 18, 40, xy=0.5)), delta=0.1)


def test_overlaps_warn_and_are_counted():
    f = gelnet.Frame([[0, 0, 0], [0.5, 0, 0], [5, 5, 5]], [1.0, 1.0, 1.0], gelnet.Box.cube(20))
    with pytest.warns(OverlapWarning, match="1 pair"):
        net = contact_network(f)
    assert net.n_bonds == 1


def test_bad_parameters():
    f = gelnet.Frame([[0, 0, 0]], [1.0], gelnet.Box.cube(10))
    with pytest.raises(InvalidInputError, match="'delta' parameter of contact_network must be a finite float >= 0"):
        contact_network(f, delta=-1)
    with pytest.raises(InvalidInputError, match="'method'"):
        contact_network(f, method="fast")
    with pytest.raises(InvalidInputError, match="takes a gelnet.Frame"):
        contact_network("not a frame")


def test_kinds_by_size_and_type():
    box = gelnet.Box.cube(30)
    pos = [[0, 0, 0], [2.0, 0, 0], [5.0, 0, 0], [9.0, 0, 0]]
    f = gelnet.Frame(pos, [1, 1, 2, 2], box, typeid=[0, 0, 1, 1], types=["small", "large"])
    assert list(contact_network(f).kind) == ["SS", "SL", "LL"]
    assert list(contact_network(f, kinds="type").kind) == ["small-small", "small-large", "large-large"]
    f3 = gelnet.Frame(pos, [1, 1, 2, 2.5], box)
    with pytest.raises(InvalidInputError, match="'size'"):
        contact_network(f3, kinds="size")


def test_from_edges_matches_networkx_and_validates(rng):
    g = nx.gnm_random_graph(40, 80, seed=int(rng.integers(1 << 31)))
    e = np.array(g.edges())
    net = ContactNetwork.from_edges(e[:, 1], e[:, 0], n_particles=40)
    assert nx.utils.graphs_equal(net.to_networkx(), nx.Graph(g)) or set(map(frozenset, net.to_networkx().edges())) == set(map(frozenset, g.edges()))
    np.testing.assert_array_equal(net.components(), net.components())
    n_comp = len(set(net.components()))
    assert n_comp == nx.number_connected_components(g)
    with pytest.raises(InvalidInputError, match="duplicated"):
        ContactNetwork.from_edges([0, 1], [1, 0])
    with pytest.raises(InvalidInputError, match="self-loops"):
        ContactNetwork.from_edges([0], [0])


def test_from_edges_with_frame_recovers_geometry(rng):
    frame = random_frame(BOXES["sheared"](), rng, n=300)
    net = _quiet(frame, delta=0.2)
    rebuilt = ContactNetwork.from_edges(net.j, net.i, frame=frame)
    assert_same_network(rebuilt, net)


@pytest.mark.slow
def test_large_system_against_kdtree(rng):
    box = gelnet.Box.cube(110)
    frame = random_frame(box, rng, n=100_000)
    assert_same_network(_quiet(frame, delta=0.05, method="cell"), _quiet(frame, delta=0.05, method="kdtree"))
