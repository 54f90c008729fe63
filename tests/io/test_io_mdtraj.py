"""mdtraj reader: unit-cell vectors -> Box with the rotation applied to positions; radii; units."""

from __future__ import annotations

import sys
import types as pytypes
import warnings

import numpy as np
import pytest

import gelnet
import gelnet.io
from gelnet.errors import InvalidInputError, MissingDependencyError
from gelnet.io._mdtraj import frame_from_mdtraj

md = pytest.importorskip("mdtraj")


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _fake_traj(xyz, vectors, names):
    atoms = [pytypes.SimpleNamespace(name=n, element=None, residue=pytypes.SimpleNamespace(name="R")) for n in names]
    return pytypes.SimpleNamespace(xyz=xyz[None], unitcell_vectors=None if vectors is None else vectors[None],
                                   topology=pytypes.SimpleNamespace(atoms=atoms), time=np.array([2.5]))


def test_rotated_cell_is_rotated_back(rng):
    """A general (rotated) cell becomes HOOMD's orientation; fractional coordinates and distances are preserved."""
    box = gelnet.Box(3.0, 3.5, 4.0, xy=0.3, xz=-0.2, yz=0.4)
    s = rng.uniform(-0.5, 0.5, (15, 3))
    R = _rotation(rng)
    vectors = box.to_vectors() @ R.T  # rows rotated
    xyz = box.cartesian(s) @ R.T
    f = frame_from_mdtraj(_fake_traj(xyz, vectors, ["A"] * 15), 0, radius=0.1)
    np.testing.assert_allclose(f.box.matrix, box.matrix, atol=1e-12)
    np.testing.assert_allclose(f.box.fractional(f.positions), s, atol=1e-12)
    d_in = np.linalg.norm(xyz[:, None] - xyz[None], axis=-1)
    d_out = np.linalg.norm(f.positions[:, None] - f.positions[None], axis=-1)
    np.testing.assert_allclose(d_out, d_in, atol=1e-12)
    assert f.time == 2.5


def test_in_memory_trajectory_keeps_nm(rng):
    n = 8
    top = md.Topology()
    chain = top.add_chain()
    for k in range(n):
        top.add_atom("S" if k % 2 else "L", None, top.add_residue("COL", chain))
    xyz = rng.uniform(0, 2, (2, n, 3)).astype(np.float32)
    traj = md.Trajectory(xyz, top, unitcell_lengths=[[3.0, 3.0, 3.0]] * 2, unitcell_angles=[[90, 90, 75]] * 2)
    with gelnet.io.open(traj, radius={"S": 0.05, "L": 0.1}) as t:
        assert len(t) == 2 and t.format == "mdtraj"
        f = t[-1]
    np.testing.assert_allclose(f.positions, xyz[1], atol=1e-6)  # nanometres, unchanged
    np.testing.assert_allclose(f.box.matrix, traj.unitcell_vectors[1].T, atol=1e-5)
    np.testing.assert_array_equal(f.radii, np.where(np.arange(n) % 2, 0.05, 0.1))
    with pytest.raises(InvalidInputError, match="no particle radii"):
        gelnet.io.open(traj)[0]


def test_no_unitcell(rng):
    fake = _fake_traj(rng.uniform(0, 1, (4, 3)), None, ["A"] * 4)
    with pytest.raises(InvalidInputError, match="no unit cell"):
        frame_from_mdtraj(fake, 0, radius=0.1)
    assert frame_from_mdtraj(fake, 0, radius=0.1, open=True).box.periodic == (False, False, False)


def test_missing_mdtraj_names_package(monkeypatch, tmp_path):
    path = tmp_path / "x.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)
    monkeypatch.setitem(sys.modules, "mdtraj", None)
    with pytest.raises(MissingDependencyError, match="pip install mdtraj"):
        gelnet.io.open(path, radius=0.1)


def test_mdtraj_pdb_file(rng, tmp_path, make_frame, same_frame):
    """mdtraj's own PDB writer (nm in memory, Angstrom in the file): mdtraj reads back nm, gelnet keeps them."""
    frame = make_frame(rng)
    top = md.Topology()
    chain = top.add_chain()
    for name in frame.type_names:
        top.add_atom(str(name), None, top.add_residue("COL", chain))
    lengths, angles = frame.box.to_lengths_angles()
    traj = md.Trajectory(frame.positions[None] / 10, top, unitcell_lengths=lengths[None] / 10, unitcell_angles=angles[None])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj.save_pdb(str(tmp_path / "m.pdb"))
    got = gelnet.io.read_frame(tmp_path / "m.pdb", format="mdtraj", radius={"S": 0.05, "L": 0.1})
    want = frame.replace(positions=frame.positions / 10, radii=frame.radii / 10,
                         box=gelnet.Box.from_matrix(frame.box.matrix / 10))
    same_frame(got, want, atol=2e-4, box_atol=2e-4)
