"""write_gsd: per-particle and per-bond properties, bonds, atomic writes; checked by reading with gsd itself."""

from __future__ import annotations

import os

import gsd.hoomd
import numpy as np
import pandas as pd
import pytest

import gelnet
import gelnet.io
from gelnet.errors import InvalidInputError


def _brute_bonds(frame, delta):
    """O(N^2) contacts: pairs with |r_ij| - (a_i + a_j) <= delta under the minimum image."""
    out = []
    for a in range(frame.n_particles):
        d = frame.box.minimum_image(frame.positions - frame.positions[a])
        h = np.linalg.norm(d, axis=1) - (frame.radii + frame.radii[a])
        out += [(a, b) for b in range(a + 1, frame.n_particles) if h[b] <= delta]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _lattice_frame(rng):
    """A jittered 4x4x4 lattice in a tilted box: no deep overlaps, a few dozen contacts at delta = 1."""
    box = gelnet.Box(10.0, 11.0, 12.0, xy=0.3, xz=-0.2, yz=0.1)
    g = (np.arange(4) + 0.5) / 4 - 0.5
    s = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.uniform(-0.01, 0.01, (64, 3))
    typeid = rng.integers(0, 2, 64)
    return gelnet.Frame(box.cartesian(s), np.where(typeid, 1.0, 0.5), box, typeid=typeid, types=("S", "L"))


def test_properties_and_bonds_as_gsd_stores_them(rng, tmp_path):
    frame = _lattice_frame(rng)
    net = gelnet.topology.contact_network(frame, delta=1.0)
    np.testing.assert_array_equal(np.stack([net.i, net.j], 1), _brute_bonds(frame, 1.0))
    assert net.n_bonds > 0
    q = rng.normal(size=frame.n_particles)
    label = rng.integers(0, 5, frame.n_particles)
    gelnet.io.write_gsd(
        tmp_path / "p.gsd", frame, network=net,
        particle_properties={"q": q, "cluster": label, "rattler": q > 0},
        bond_properties={"h": net.h, "ebc": np.arange(net.n_bonds, dtype=np.float64)},
        log={"stress_xy": 0.125},
    )
    with gsd.hoomd.open(tmp_path / "p.gsd", "r") as f:
        g = f[0]
    np.testing.assert_array_equal(g.log["particles/q"], q)
    np.testing.assert_array_equal(g.log["particles/cluster"], label)
    np.testing.assert_array_equal(g.log["particles/rattler"], (q > 0).astype(np.uint8))
    np.testing.assert_array_equal(g.log["bonds/h"], net.h)
    assert g.bonds.N == net.n_bonds
    np.testing.assert_array_equal(g.bonds.group, np.stack([net.i, net.j], 1))
    kinds = np.asarray(g.bonds.types)[g.bonds.typeid]
    np.testing.assert_array_equal(kinds, net.kind)
    assert set(g.bonds.types) <= {"SS", "SL", "LL"}
    assert g.log["stress_xy"][0] == 0.125
    np.testing.assert_array_equal(g.particles.diameter, 2 * frame.radii)
    np.testing.assert_array_equal(g.configuration.box, frame.box.to_hoomd())


def test_bond_table_dataframe_defines_bonds(rng, tmp_path):
    frame = _lattice_frame(rng)
    pairs = _brute_bonds(frame, 1.0)
    table = pd.DataFrame({"i": pairs[:, 0], "j": pairs[:, 1],
                          "bridge": pd.Categorical(rng.choice(["none", "SB", "MB"], len(pairs)), categories=["none", "SB", "MB"]),
                          "h": rng.random(len(pairs))})
    gelnet.io.write_gsd(tmp_path / "b.gsd", frame, bond_properties=table, bond_types="bridge")
    with gsd.hoomd.open(tmp_path / "b.gsd", "r") as f:
        g = f[0]
    np.testing.assert_array_equal(g.bonds.group, pairs)
    np.testing.assert_array_equal(np.asarray(g.bonds.types)[g.bonds.typeid], table["bridge"].astype(str))
    np.testing.assert_array_equal(g.log["bonds/bridge"], table["bridge"].cat.codes)
    np.testing.assert_array_equal(g.log["bonds/h"], table["h"])


def test_multi_frame_properties(rng, tmp_path, make_frame):
    frames = [make_frame(rng, n=20, step=s) for s in range(3)]
    values = [rng.random(20) for _ in frames]
    gelnet.io.write_gsd(tmp_path / "m.gsd", frames, particle_properties={"v": values})
    gelnet.io.write_gsd(tmp_path / "m2.gsd", frames, particle_properties=[{"v": v} for v in values])
    for name in ("m.gsd", "m2.gsd"):
        with gsd.hoomd.open(tmp_path / name, "r") as f:
            for k in range(3):
                np.testing.assert_array_equal(f[k].log["particles/v"], values[k])
                assert f[k].bonds.N == 0
    with pytest.raises(InvalidInputError, match="one array per frame"):
        gelnet.io.write_gsd(tmp_path / "bad.gsd", frames, particle_properties={"v": values[:2]})


def test_precision_single(rng, tmp_path, make_frame):
    frame = make_frame(rng)
    gelnet.io.write_gsd(tmp_path / "s.gsd", frame, precision="single")
    with gsd.hoomd.open(tmp_path / "s.gsd", "r") as f:
        assert f[0].particles.position.dtype == np.float32
    got = gelnet.io.read_frame(tmp_path / "s.gsd")
    np.testing.assert_array_equal(got.positions, frame.positions.astype(np.float32))


def test_atomic_write_keeps_old_file_on_error(rng, tmp_path, make_frame):
    path = tmp_path / "keep.gsd"
    gelnet.io.write_gsd(path, make_frame(rng))
    before = path.read_bytes()
    with pytest.raises(InvalidInputError, match="must have length"):
        gelnet.io.write_gsd(path, make_frame(rng), particle_properties={"q": np.zeros(3)})
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["keep.gsd"]  # no temporary file left behind


def test_write_validation(rng, tmp_path, make_frame):
    frame = make_frame(rng)
    with pytest.raises(InvalidInputError, match="empty"):
        gelnet.io.write_gsd(tmp_path / "x.gsd", [])
    with pytest.raises(InvalidInputError, match="gelnet.Frame"):
        gelnet.io.write_gsd(tmp_path / "x.gsd", [object()])
    with pytest.raises(InvalidInputError, match="need bonds"):
        gelnet.io.write_gsd(tmp_path / "x.gsd", frame, bond_properties={"h": np.zeros(3)})
    with pytest.raises(InvalidInputError, match="precision"):
        gelnet.io.write_gsd(tmp_path / "x.gsd", frame, precision="half")


def test_open_box_and_origin_survive_a_gsd_round_trip(rng, tmp_path):
    """Confocal data: an open box centred off 0. HOOMD's box is periodic and centred at 0, so without gelnet's own
    log chunks the re-read frame would wrap and bond particles on opposite faces (brute force as reference)."""
    pos = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [10.0, 0.0, 8.0], [10.0, 12.0, 0.0], [10.0, 6.0, 4.0]])
    pos += rng.uniform(-0.01, 0.01, pos.shape)
    frame = gelnet.io.read_frame(pd.DataFrame(pos, columns=list("xyz")).assign(radius=1.0))
    assert frame.box.periodic == (False, False, False) and np.any(frame.box.origin != 0)
    assert gelnet.topology.contact_network(frame).n_bonds == 0 == len(_brute_bonds(frame, 0.05))
    gelnet.io.write_gsd(tmp_path / "c.gsd", frame)
    back = gelnet.io.read_frame(tmp_path / "c.gsd")
    assert back.box.periodic == frame.box.periodic
    np.testing.assert_array_equal(back.box.origin, frame.box.origin)
    np.testing.assert_array_equal(back.positions, frame.positions)
    assert gelnet.topology.contact_network(back).n_bonds == 0
    # a mixed box (a slab periodic in x and y) too
    slab = gelnet.Frame(pos, 1.0, gelnet.Box(30, 30, 30, periodic=(True, True, False), origin=[10, 6, 4]))
    gelnet.io.write_gsd(tmp_path / "s.gsd", slab)
    again = gelnet.io.read_frame(tmp_path / "s.gsd")
    assert again.box.periodic == (True, True, False)
    np.testing.assert_array_equal(again.box.origin, [10, 6, 4])
