"""MDAnalysis reader: triclinic box conversion, radii, missing boxes, missing package."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

import gelnet
import gelnet.io
from gelnet.errors import InvalidInputError, MissingDependencyError

mda = pytest.importorskip("MDAnalysis")


def _universe(n, positions, dims=None, *, radii=None, names=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u = mda.Universe.empty(n, trajectory=True)
        u.add_TopologyAttr("names", names if names is not None else ["A"] * n)
        if radii is not None:
            u.add_TopologyAttr("radii", radii)
        u.atoms.positions = positions
        if dims is not None:
            u.dimensions = dims
    return u


@pytest.mark.parametrize(
    "dims",
    [[10, 11.18034, 10, 90, 90, 63.43495], [12, 13, 14, 80, 100, 70], [9, 9, 9, 90, 90, 90], [10, 12, 11, 95, 85, 110]],
)
def test_tilted_box_matches_mdanalysis_vectors(dims, rng):
    """gelnet's box matrix columns equal MDAnalysis's triclinic_dimensions rows (its own conversion)."""
    n = 20
    u = _universe(n, rng.uniform(0, 8, (n, 3)), dims, radii=np.ones(n))
    f = gelnet.io.as_frame(u)
    np.testing.assert_allclose(f.box.matrix, u.trajectory.ts.triclinic_dimensions.T.astype(np.float64), atol=2e-5)
    np.testing.assert_allclose(f.positions, u.atoms.positions.astype(np.float64))
    lengths, angles = f.box.to_lengths_angles()
    np.testing.assert_allclose(lengths, dims[:3], rtol=1e-5)
    np.testing.assert_allclose(angles, dims[3:], atol=1e-4)


def test_issue_cell_is_xy_half():
    """Lengths 10, 11.18, 10 and angles 90, 90, 63.43 are HOOMD's [10, 10, 10, xy=0.5]."""
    u = _universe(1, np.zeros((1, 3)), [10, np.sqrt(125), 10, 90, 90, np.degrees(np.arctan(2.0))], radii=[1.0])
    box = gelnet.io.as_frame(u).box
    np.testing.assert_allclose([box.Lx, box.Ly, box.Lz, box.xy, box.xz, box.yz], [10, 10, 10, 0.5, 0, 0], atol=1e-5)


def test_radii_from_topology_or_option(rng):
    n = 6
    names = ["S", "L", "S", "L", "S", "L"]
    u = _universe(n, rng.uniform(0, 8, (n, 3)), [10, 10, 10, 90, 90, 90], radii=np.arange(1, n + 1) / 2, names=names)
    np.testing.assert_array_equal(gelnet.io.open(u)[0].radii, np.arange(1, n + 1) / 2)
    f = gelnet.io.open(u, radius={"S": 1.0, "L": 2.0})[0]
    np.testing.assert_array_equal(f.radii, [1, 2, 1, 2, 1, 2])
    np.testing.assert_array_equal(f.type_names, names)
    bare = _universe(n, rng.uniform(0, 8, (n, 3)), [10, 10, 10, 90, 90, 90], names=names)
    with pytest.raises(InvalidInputError, match=r"no 'radii'.*\['L', 'S'\]"):
        gelnet.io.open(bare)[0]


def test_no_box_needs_box_or_open(rng, tmp_path):
    n = 10
    pos = rng.uniform(-3, 3, (n, 3))
    u = _universe(n, pos, None, radii=np.ones(n))
    with pytest.raises(InvalidInputError, match="box=.*open=True"):
        gelnet.io.as_frame(u)
    path = tmp_path / "a.xyz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u.atoms.write(str(path))
    with pytest.raises(InvalidInputError, match="no unit cell"):
        gelnet.io.read_frame(path, radius=1.0)
    f = gelnet.io.read_frame(path, radius=1.0, open=True)
    assert f.box.periodic == (False, False, False)
    np.testing.assert_allclose(f.box.origin, (pos.min(0) + pos.max(0)) / 2, atol=1e-4)
    np.testing.assert_allclose([f.box.Lx, f.box.Ly, f.box.Lz], pos.max(0) - pos.min(0), atol=1e-4)
    f = gelnet.io.read_frame(path, radius=1.0, box=[20, 20, 20, 0.1, 0, 0])
    assert f.box == gelnet.Box(20, 20, 20, 0.1)


def test_multi_frame_dcd(rng, tmp_path):
    """A 3-frame DCD with a changing tilt: each frame's box and positions come back (MDAnalysis as reference)."""
    n = 12
    u = _universe(n, rng.uniform(0, 8, (n, 3)), [10, 10, 10, 90, 90, 90], names=["A"] * n)
    top, dcd = tmp_path / "t.pdb", tmp_path / "t.dcd"
    boxes = [gelnet.Box(10, 10, 10, xy=xy) for xy in (0.0, 0.2, 0.4)]
    positions = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u.atoms.write(str(top))
        with mda.Writer(str(dcd), n_atoms=n) as w:
            for b in boxes:
                positions.append(rng.uniform(-5, 5, (n, 3)))
                u.atoms.positions = positions[-1]
                u.dimensions = np.concatenate(b.to_lengths_angles())
                w.write(u.atoms)
    with gelnet.io.open(dcd, topology=top, radius=0.5) as traj:
        assert len(traj) == 3
        for k in (-1, 0, 1):
            f = traj[k]
            assert f.box.isclose(boxes[k], rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(f.positions, positions[k], atol=1e-5)
        steps = [f.step for f in traj[::2]]  # the DCD header's step numbers (istart + k * nsavc)
        assert steps[1] - steps[0] == 2


def test_missing_mdanalysis_names_package(monkeypatch, tmp_path):
    path = tmp_path / "a.xyz"
    path.write_text("1\n\nA 0 0 0\n")
    monkeypatch.setitem(sys.modules, "MDAnalysis", None)  # makes `import MDAnalysis` fail
    with pytest.raises(MissingDependencyError, match="pip install MDAnalysis"):
        gelnet.io.open(path, radius=1.0, open=True)


def test_corrupt_input_file(tmp_path):
    path = tmp_path / "broken.pdb"
    path.write_bytes(b"\x00\x01 not a pdb \xff" * 10)
    with pytest.raises(gelnet.errors.GelnetError):
        gelnet.io.read_frame(path, radius=1.0)


def _dump(n_frames, n=2):
    out = []
    for k in range(n_frames):
        out += ["ITEM: TIMESTEP", str(100 * k), "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS pp pp pp",
                "0 10", "0 10", "0 10", "ITEM: ATOMS id type x y z"]
        out += [f"{a + 1} 1 {2.0 * a + 0.1 * k} 0 0" for a in range(n)]
    return out


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_lammps_dump_cut_mid_frame_is_corrupt_not_one_frame_short(tmp_path):
    """MDAnalysis indexes the complete frames only: a dump cut inside its last frame would read as one frame shorter
    and its 'last frame' would be an earlier one (a run killed mid-write)."""
    from gelnet.errors import CorruptFileError

    good = tmp_path / "good.lammpstrj"
    good.write_text("\n".join(_dump(3)) + "\n")
    with gelnet.io.open(good, radius=1.0) as t:
        assert len(t) == 3
    lines = _dump(3)
    for cut in (2, 9, 10):  # inside the header, right after it, one atom line in
        bad = tmp_path / f"cut{cut}.lammpstrj"
        bad.write_text("\n".join(lines[: 2 * 11 + cut]) + "\n")
        with pytest.raises(CorruptFileError, match="ends in an incomplete frame after its 2 complete ones"):
            gelnet.io.open(bad, radius=1.0)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_bad_selection_and_missing_topology(tmp_path):
    from gelnet.errors import EmptyNetworkError, MissingFileError

    path = tmp_path / "g.lammpstrj"
    path.write_text("\n".join(_dump(1)) + "\n")
    with pytest.raises(InvalidInputError, match="not valid MDAnalysis selection syntax"):
        gelnet.io.read_frame(path, radius=1.0, select="nonsense ((")
    with pytest.raises(EmptyNetworkError, match="matches none of the 2 atoms"):
        gelnet.io.read_frame(path, radius=1.0, select="type 7")
    with pytest.raises(MissingFileError, match="topology file .*nope.psf' does not exist"):
        gelnet.io.read_frame(path, radius=1.0, topology=tmp_path / "nope.psf")
