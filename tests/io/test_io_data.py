"""The reference files in tests/data read back as the analytic lattice they were made from (see tests/data/README.md)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import gelnet
import gelnet.io

DATA = pathlib.Path(__file__).resolve().parent.parent / "data"


def lattice(xy=0.5):
    box = gelnet.Box(6, 6, 6, xy, 0.1, -0.2)
    s, t = [], []
    for i in range(3):
        for j in range(3):
            for k in range(3):
                s.append([(i + 0.5) / 3 - 0.5, (j + 0.5) / 3 - 0.5, (k + 0.5) / 3 - 0.5])
                t.append((i + j + k) % 2)
    t = np.array(t)
    return box, box.cartesian(np.array(s)), np.where(t, "L", "S"), np.where(t, 1.0, 0.5)


def test_gsd_reference():
    with gelnet.io.open(DATA / "lattice_tilted.gsd") as traj:
        assert len(traj) == 2
        for k, xy in enumerate((0.5, 0.6)):
            f = traj[k]
            box, pos, names, radii = lattice(xy)
            assert f.box.isclose(box, rtol=1e-7, atol=1e-7)
            np.testing.assert_allclose(f.positions, pos, atol=1e-6)
            np.testing.assert_array_equal(f.type_names, names)
            np.testing.assert_array_equal(f.radii, radii)
            np.testing.assert_array_equal(f.ids, 100 + np.arange(27))
            assert f.step == 1000 * k
            assert f.strain == pytest.approx(0.1 * k)
        log = traj.read_log()
        np.testing.assert_allclose(log["strain"], [0.0, 0.1], atol=1e-7)
        assert traj.frame_log(1)["particles/id"].shape == (27,)
        assert gelnet.io.read_frame(DATA / "lattice_tilted.gsd", keep_solvent=True).n_particles == 32


def test_trackpy_reference():
    with gelnet.io.open(DATA / "lattice_trackpy.csv", radius=0.5, box=gelnet.Box(6, 6, 6, 0.5, 0.1, -0.2)) as traj:
        assert len(traj) == 2
        for k, xy in enumerate((0.5, 0.6)):
            _, pos, _, _ = lattice(xy)
            np.testing.assert_allclose(traj[k].positions, pos, atol=1e-9)
            np.testing.assert_array_equal(traj[k].ids, np.arange(27))


def test_trackmate_reference():
    f = gelnet.io.read_frame(DATA / "lattice_trackmate_spots.csv")
    _, pos, _, radii = lattice()
    np.testing.assert_allclose(f.positions, pos, atol=1e-9)
    np.testing.assert_array_equal(f.radii, radii)
    assert f.box.periodic == (False, False, False)
    np.testing.assert_allclose(f.box.origin, (pos.min(0) + pos.max(0)) / 2, atol=1e-9)


def test_lammps_data_reference():
    pytest.importorskip("MDAnalysis")
    f = gelnet.io.read_frame(DATA / "lattice_tilted.data", atom_style="id type x y z", radius={"1": 0.5, "2": 1.0})
    box, pos, names, radii = lattice()
    assert f.box.isclose(box, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(f.positions, pos, atol=1e-5)
    np.testing.assert_array_equal(f.radii, radii)
    np.testing.assert_array_equal(f.type_names, np.where(names == "L", "2", "1"))
    np.testing.assert_array_equal(f.ids, np.arange(1, 28))
