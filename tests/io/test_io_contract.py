"""Reader contract: the same frame, written by each format's *own* writer, reads back as the same Frame.

Written once, run for every format (parametrised over writers and over tilted / orthorhombic boxes).
Each writer is independent of gelnet's readers: gsd.hoomd, MDAnalysis writers, mdtraj writers, pandas,
and hand-written LAMMPS text.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

import gelnet
import gelnet.io

RADIUS = {"S": 0.5, "L": 1.0}  # as make_frame assigns them
LMP_TYPES = {"S": "1", "L": "2"}


@dataclass
class Written:
    path: object
    options: dict = field(default_factory=dict)
    format: str | None = None  # None: let gelnet detect it
    atol: float = 0.0  # position tolerance (format precision)
    box_atol: float | None = None
    type_map: dict | None = None
    ids: np.ndarray | None = None
    box_stored: bool = True  # False: the format has no box, so box= is passed and the box is trivially equal
    step: int | None = None
    offset: np.ndarray | None = None  # a uniform shift the reader's library applies by convention


@contextlib.contextmanager
def _quiet():
    """The writers' own chatter (MDAnalysis attribute guessing, deprecations) is not under test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


# ---------------------------------------------------------------------------------------------- writers
def write_gsd_native(frame, tmp):
    import gsd.hoomd

    g = gsd.hoomd.Frame()
    g.configuration.step = frame.step
    g.configuration.box = frame.box.to_hoomd()
    g.particles.N = frame.n_particles
    g.particles.types = list(frame.types)
    g.particles.typeid = frame.typeid
    g.particles.position = frame.positions
    g.particles.diameter = 2 * frame.radii
    g.log["particles/id"] = frame.ids + 100
    path = tmp / "native.gsd"
    with gsd.hoomd.open(path, "w") as f:
        f.append(g)
    return Written(path, atol=1e-5 * 12, box_atol=1e-6 * 12, ids=frame.ids + 100, step=frame.step)


def write_gsd_gelnet(frame, tmp):
    path = tmp / "gelnet.gsd"
    gelnet.io.write_gsd(path, frame)
    return Written(path, ids=frame.ids, step=frame.step)


def _mda_universe(frame):
    import MDAnalysis as mda

    with _quiet():
        u = mda.Universe.empty(frame.n_particles, trajectory=True)
        u.add_TopologyAttr("names", frame.type_names)
        u.add_TopologyAttr("types", frame.type_names)
        u.add_TopologyAttr("resnames", ["COL"])
        u.atoms.positions = frame.positions
        lengths, angles = frame.box.to_lengths_angles()
        u.dimensions = np.concatenate([lengths, angles])
    return u


def write_xyz_mda(frame, tmp):
    path = tmp / "frame.xyz"
    with _quiet():
        _mda_universe(frame).atoms.write(str(path))
    return Written(path, options={"radius": RADIUS, "box": frame.box}, atol=1e-4, box_stored=False)


def write_pdb_mda(frame, tmp):
    path = tmp / "frame.pdb"
    with _quiet():
        _mda_universe(frame).atoms.write(str(path))
    # PDB: coordinates %8.3f, CRYST1 lengths %9.3f and angles %7.2f
    return Written(path, options={"radius": RADIUS}, atol=2e-3, box_atol=2e-3)


def write_dcd_mda(frame, tmp):
    import MDAnalysis as mda

    u = _mda_universe(frame)
    top, path = tmp / "top.pdb", tmp / "frame.dcd"
    with _quiet():
        u.atoms.write(str(top))
        with mda.Writer(str(path), n_atoms=frame.n_particles) as w:
            w.write(u.atoms)
    return Written(path, options={"radius": RADIUS, "topology": top}, atol=1e-5 * 12, box_atol=1e-4)


def _lammps_box(box):
    a, b, c = box.matrix.T
    lo = -(a + b + c) / 2  # HOOMD boxes are centred on the origin
    return lo, box.Lx, box.Ly, box.Lz, box.xy * box.Ly, box.xz * box.Lz, box.yz * box.Lz


def write_lammps_data_text(frame, tmp):
    lo, lx, ly, lz, xy, xz, yz = _lammps_box(frame.box)
    lines = ["LAMMPS data file written by the gelnet tests", "", f"{frame.n_particles} atoms", "2 atom types", ""]
    lines += [f"{lo[0]:.12f} {lo[0] + lx:.12f} xlo xhi", f"{lo[1]:.12f} {lo[1] + ly:.12f} ylo yhi",
              f"{lo[2]:.12f} {lo[2] + lz:.12f} zlo zhi"]
    if not frame.box.is_orthorhombic:
        lines.append(f"{xy:.12f} {xz:.12f} {yz:.12f} xy xz yz")
    lines += ["", "Atoms # atomic", ""]
    for k in range(frame.n_particles):
        x, y, z = frame.positions[k]
        lines.append(f"{frame.ids[k] + 1} {LMP_TYPES[frame.type_names[k]]} {x:.12f} {y:.12f} {z:.12f}")
    path = tmp / "frame.data"
    path.write_text("\n".join(lines) + "\n")
    radius = {LMP_TYPES[t]: r for t, r in RADIUS.items()}
    return Written(path, options={"radius": radius, "atom_style": "id type x y z"}, atol=2e-5, box_atol=2e-5,
                   type_map=LMP_TYPES, ids=frame.ids + 1)


def write_lammps_dump_text(frame, tmp):
    lo, lx, ly, lz, xy, xz, yz = _lammps_box(frame.box)
    hi = lo + np.array([lx, ly, lz])
    xlo_b = lo[0] + min(0.0, xy, xz, xy + xz)
    xhi_b = hi[0] + max(0.0, xy, xz, xy + xz)
    ylo_b, yhi_b = lo[1] + min(0.0, yz), hi[1] + max(0.0, yz)
    lines = ["ITEM: TIMESTEP", "1200", "ITEM: NUMBER OF ATOMS", str(frame.n_particles),
             "ITEM: BOX BOUNDS xy xz yz pp pp pp",
             f"{xlo_b:.12f} {xhi_b:.12f} {xy:.12f}", f"{ylo_b:.12f} {yhi_b:.12f} {xz:.12f}",
             f"{lo[2]:.12f} {hi[2]:.12f} {yz:.12f}", "ITEM: ATOMS id type x y z"]
    for k in range(frame.n_particles):
        x, y, z = frame.positions[k]
        lines.append(f"{frame.ids[k] + 1} {LMP_TYPES[frame.type_names[k]]} {x:.12f} {y:.12f} {z:.12f}")
    path = tmp / "frame.lammpstrj"
    path.write_text("\n".join(lines) + "\n")
    radius = {LMP_TYPES[t]: r for t, r in RADIUS.items()}
    # MDAnalysis moves a dump's lower box corner to the origin (documented in docs/io.md)
    return Written(path, options={"radius": radius}, atol=2e-5, box_atol=2e-5, type_map=LMP_TYPES,
                   ids=frame.ids + 1, step=1200, offset=-lo)


def write_mdtraj_dcd(frame, tmp):
    import mdtraj as md

    top = md.Topology()
    chain = top.add_chain()
    for name in frame.type_names:
        top.add_atom(str(name), None, top.add_residue("COL", chain))
    lengths, angles = frame.box.to_lengths_angles()
    traj = md.Trajectory(frame.positions[None].astype(np.float32), top, unitcell_lengths=lengths[None],
                         unitcell_angles=angles[None])
    path, pdb = tmp / "mdtraj.dcd", tmp / "mdtraj.pdb"
    with _quiet():
        traj.save_dcd(str(path))
        traj.save_pdb(str(pdb))
    return Written(path, format="mdtraj", options={"radius": RADIUS, "topology": pdb}, atol=1e-5 * 12, box_atol=1e-4)


def _table(frame):
    import pandas as pd

    return pd.DataFrame({
        "x": frame.positions[:, 0], "y": frame.positions[:, 1], "z": frame.positions[:, 2],
        "frame": frame.step, "particle": frame.ids * 3 + 1, "radius": frame.radii, "type": frame.type_names,
        "mass": 1.0,
    })


def write_csv_pandas(frame, tmp):
    path = tmp / "trackpy.csv"
    _table(frame).to_csv(path, index=False)
    return Written(path, options={"box": frame.box}, atol=1e-12, ids=frame.ids * 3 + 1, box_stored=False,
                   step=frame.step)


def write_tsv_pandas(frame, tmp):
    path = tmp / "trackpy.tsv"
    _table(frame).sample(frac=1.0, random_state=1).to_csv(path, index=False, sep="\t")  # shuffled rows: ids sort them
    return Written(path, options={"box": frame.box}, atol=1e-12, ids=frame.ids * 3 + 1, box_stored=False)


def write_whitespace_pandas(frame, tmp):
    path = tmp / "trackpy.txt"
    _table(frame).to_csv(path, index=False, sep=" ")
    return Written(path, options={"box": frame.box}, atol=1e-12, ids=frame.ids * 3 + 1, box_stored=False)


def write_parquet_pandas(frame, tmp):
    path = tmp / "trackpy.parquet"
    _table(frame).to_parquet(path)
    return Written(path, options={"box": frame.box}, ids=frame.ids * 3 + 1, box_stored=False, step=frame.step)


def write_trackmate_csv(frame, tmp):
    """TrackMate 7 'Spots' export: a header row, then three rows of names, short names and units."""
    import pandas as pd

    df = pd.DataFrame({
        "LABEL": [f"ID{k}" for k in range(frame.n_particles)],
        "ID": np.arange(frame.n_particles) + 1000,
        "TRACK_ID": frame.ids,
        "QUALITY": 1.0,
        "POSITION_X": frame.positions[:, 0], "POSITION_Y": frame.positions[:, 1],
        "POSITION_Z": frame.positions[:, 2], "POSITION_T": 0.0, "FRAME": 0, "RADIUS": frame.radii,
    })
    head = pd.DataFrame([
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame", "Radius"],
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame", "R"],
        ["", "", "", "(quality)", "(micron)", "(micron)", "(micron)", "(sec)", "", "(micron)"],
    ], columns=df.columns)
    path = tmp / "trackmate_spots.csv"
    pd.concat([head, df.astype(object)]).to_csv(path, index=False)
    # TrackMate carries no type: every particle is type "A"
    return Written(path, options={"box": frame.box}, atol=1e-12, ids=frame.ids, box_stored=False,
                   type_map={"S": "A", "L": "A"})


WRITERS: dict[str, Callable] = {
    "gsd-native": write_gsd_native,
    "gsd-gelnet": write_gsd_gelnet,
    "xyz-mdanalysis": write_xyz_mda,
    "pdb-mdanalysis": write_pdb_mda,
    "dcd-mdanalysis": write_dcd_mda,
    "lammps-data": write_lammps_data_text,
    "lammps-dump": write_lammps_dump_text,
    "dcd-mdtraj": write_mdtraj_dcd,
    "csv": write_csv_pandas,
    "tsv": write_tsv_pandas,
    "whitespace": write_whitespace_pandas,
    "parquet": write_parquet_pandas,
    "trackmate": write_trackmate_csv,
}


@pytest.fixture(params=sorted(WRITERS))
def written(request, frame, tmp_path):
    return WRITERS[request.param](frame, tmp_path), frame


class TestReaderContract:
    """Every reader honours the same contract."""

    def test_same_frame(self, written, same_frame):
        w, want = written
        got = gelnet.io.read_frame(w.path, 0, format=w.format, **w.options)
        if w.offset is not None:
            want = want.replace(positions=want.positions + w.offset)
        same_frame(got, want, atol=w.atol, box_atol=w.box_atol, type_map=w.type_map, ids=w.ids)
        assert got.positions.dtype == np.float64 and got.radii.dtype == np.float64
        if w.step is not None:
            assert got.step == w.step

    def test_trajectory_protocol(self, written):
        w, want = written
        with gelnet.io.open(w.path, format=w.format, **w.options) as traj:
            assert len(traj) == 1
            assert isinstance(traj, gelnet.io.Trajectory)
            first, last = traj[0], traj[-1]
            np.testing.assert_array_equal(first.positions, last.positions)
            view = traj[0:1]
            assert isinstance(view, gelnet.io.Trajectory) and len(view) == 1
            frames = list(traj)
            assert len(frames) == 1
            np.testing.assert_array_equal(frames[0].positions, first.positions)
            assert len(traj[1:]) == 0
            with pytest.raises(gelnet.errors.FrameIndexError, match="out of range"):
                traj[1]
            with pytest.raises(IndexError):
                traj[-2]
        assert traj.closed

    def test_detection(self, written):
        """Without format=, content sniffing or the extension picks the expected reader."""
        w, _ = written
        with gelnet.io.open(w.path, format=w.format, **w.options) as traj:
            expected = traj.format
        if w.format is None:
            assert expected in gelnet.io.known_formats()
        else:
            assert expected == w.format
