"""Reader for everything MDAnalysis reads (LAMMPS data/dump, XYZ, PDB, DCD, XTC, GRO, ...).

MDAnalysis is imported lazily. Its ``dimensions`` (lengths a, b, c and angles alpha,
beta, gamma in degrees) describe a cell with a along x and b in the xy plane, which is
HOOMD's orientation, so the box converts without rotating positions.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from typing import Any

import numpy as np

from ..box import Box
from ..errors import CorruptFileError, EmptyNetworkError, InvalidInputError, MissingFileError
from ..frame import Frame
from ._common import resolve_box, resolve_radius, type_table
from ._gsd import GSD_MAGIC
from ._registry import register_reader, require

__all__ = ["frame_from_atomgroup", "MDAnalysisReader"]

# MDAnalysis format names for suffixes it does not map on its own
_FORMAT_BY_SUFFIX = {"lammpstrj": "LAMMPSDUMP", "dump": "LAMMPSDUMP", "lammpsdata": "DATA", "lmp": "DATA"}
_EXTENSIONS = (
    "pdb", "ent", "xyz", "dcd", "xtc", "trr", "gro", "data", "lammpsdata", "lmp", "lammpstrj", "dump",
    "mol2", "psf", "crd", "nc", "ncdf", "pqr", "tpr", "trz", "dms", "xpdb", "pdbqt", "txyz", "arc", "mmtf",
)


def _mda():
    return require("MDAnalysis", "MDAnalysis", "Reading this format through MDAnalysis")


@contextlib.contextmanager
def _quiet():
    """Silence warnings MDAnalysis issues itself (attribute guessing, masses, DCD timestep copies).

    Scoped to the calls into MDAnalysis (gelnet's own checks run outside this block).
    """
    with warnings.catch_warnings():
        # MDAnalysis/mdtraj warn with stacklevels that point into the caller, so a module filter misses them:
        # ignore everything, but only around the calls into the library
        warnings.simplefilter("ignore")
        yield


def _sniff_text(head: bytes) -> bool:
    # LAMMPS dump files open with "ITEM: TIMESTEP"; PDB with CRYST1/HEADER/ATOM records
    text = head[:200].lstrip()
    return text.startswith(b"ITEM: TIMESTEP") or text.startswith(b"CRYST1")


def _type_names(atoms) -> np.ndarray:
    for attr in ("types", "names"):
        try:
            values = getattr(atoms, attr)
        except (AttributeError, Exception):  # MDAnalysis raises NoDataError (an AttributeError/ValueError)
            continue
        return np.asarray(values).astype(str)
    return np.full(len(atoms), "A")


def _box_from_dimensions(dims) -> Box | None:
    if dims is None:
        return None
    d = np.asarray(dims, dtype=np.float64)
    if d.shape != (6,) or not np.all(np.isfinite(d)) or np.any(d[:3] <= 0):
        return None
    return Box.from_lengths_angles(d[:3], d[3:])


def frame_from_atomgroup(atomgroup: Any, radius=None, *, box=None, open: bool = False) -> Frame:  # noqa: A002
    """Convert the current timestep of an MDAnalysis ``AtomGroup`` (or ``Universe``) into a Frame.

    Parameters
    ----------
    atomgroup : MDAnalysis.AtomGroup or Universe
    radius : float, mapping type name -> float, (N,) array, or None
        Radii; default the topology's ``radii`` attribute. Type names come from the
        atoms' ``types``, else their ``names``.
    box : Box or six numbers, keyword-only
        Override or supply the box.
    open : bool, keyword-only
        For files without a unit cell: use open boundaries (a bounding box of the
        positions) instead of raising.

    Returns
    -------
    Frame
        float64 positions; box from ``dimensions`` via :meth:`Box.from_lengths_angles`;
        ids from the atoms' ``ids`` when unique, else 0..N-1; ``step`` from the
        timestep's ``step`` data (LAMMPS dumps) or the frame number; ``time`` in the
        reader's unit (ps for most MDAnalysis readers).
    """
    atoms = getattr(atomgroup, "atoms", atomgroup)
    func = "frame_from_atomgroup"
    with _quiet():
        names = _type_names(atoms)
        pos = np.asarray(atoms.positions, dtype=np.float64)
        ts = atoms.universe.trajectory.ts
        dims = ts.dimensions
        radii = resolve_radius(radius, names, func)
        if radii is None:
            try:
                radii = np.asarray(atoms.radii, dtype=np.float64)
            except Exception:  # NoDataError
                raise InvalidInputError(
                    "This MDAnalysis topology has no 'radii' attribute. Pass radius= (a float, or a mapping type "
                    f"name -> radius; the types here are {sorted(set(names.tolist()))})."
                ) from None
        try:
            ids = np.asarray(atoms.ids, dtype=np.int64)
            if len(np.unique(ids)) != len(ids):
                ids = None
        except Exception:
            ids = None
        step = ts.data.get("step", ts.frame)
        time = float(ts.time) if ts.time is not None else 0.0
    gbox = resolve_box(box, func)
    if gbox is None:
        gbox = _box_from_dimensions(dims)
    if gbox is None:
        if not open:
            raise InvalidInputError(
                "This file has no unit cell (MDAnalysis dimensions are missing or zero). Pass box= (a gelnet.Box or "
                "[Lx, Ly, Lz, xy, xz, yz]) for a periodic system, or open=True for open boundaries."
            )
        gbox = Box.bounding(pos) if len(pos) else Box(1.0, 1.0, 1.0, periodic=(False, False, False))
    typeid, types = type_table(names)
    return Frame(pos, radii, gbox, typeid=typeid, types=types, ids=ids, step=int(step), time=time)


@register_reader("mdanalysis", extensions=_EXTENSIONS, sniff=_sniff_text, aliases=("mda",))
class MDAnalysisReader:
    """Reader of any topology/trajectory MDAnalysis understands.

    Options (keyword-only): ``topology`` (a topology file; default the path itself),
    ``topology_format`` and ``mda_format`` (passed to ``MDAnalysis.Universe`` as
    ``topology_format=`` / ``format=``), ``radius``, ``box``, ``open``, ``select``
    (an MDAnalysis selection string, e.g. ``"not type W"``), and any other keyword
    for ``MDAnalysis.Universe`` (e.g. ``atom_style=`` for LAMMPS data files).
    """

    def __init__(self, source, *, topology=None, topology_format=None, mda_format=None, radius=None, box=None,
                 open: bool = False, select: str | None = None, **universe_kwargs):  # noqa: A002
        mda = _mda()
        self._options = dict(radius=radius, box=box, open=open)
        if hasattr(source, "trajectory") and hasattr(source, "atoms"):
            self.path = None
            self._universe = source
        else:
            self.path = os.fspath(source)
            with __import__("builtins").open(self.path, "rb") as fh:
                if fh.read(8) == GSD_MAGIC:
                    raise InvalidInputError(
                        f"{self.path!r} is a GSD file. MDAnalysis reads GSD tilt factors as if they were angles "
                        f"(wrong triclinic boxes), so gelnet reads GSD natively: use format='gsd' (the default)."
                    )
            suffix = self.path.rsplit(".", 1)[-1].lower() if "." in os.path.basename(self.path) else ""
            if mda_format is None and suffix in _FORMAT_BY_SUFFIX:
                mda_format = _FORMAT_BY_SUFFIX[suffix]
            if topology_format is None and topology is None and mda_format in ("DATA",):
                topology_format = "DATA"
            kwargs = dict(universe_kwargs)
            if topology_format is not None:
                kwargs["topology_format"] = topology_format
            if mda_format is not None:
                kwargs["format"] = mda_format
            args = (os.fspath(topology), self.path) if topology is not None else (self.path,)
            if topology is not None and not os.path.exists(os.fspath(topology)):
                raise MissingFileError(f"The topology file {os.fspath(topology)!r} does not exist. Check topology=.")
            try:
                with _quiet():
                    self._universe = mda.Universe(*args, **kwargs)
            except (FileNotFoundError, PermissionError):
                raise
            except Exception as exc:
                _collect_leaked_handles()  # MDAnalysis leaves the file open when its parser fails
                raise CorruptFileError(
                    f"MDAnalysis could not read {self.path!r}"
                    + (f" with topology {os.fspath(topology)!r}" if topology is not None else "")
                    + f": {type(exc).__name__}: {exc}. Check topology=, topology_format= and mda_format=."
                ) from exc
        if self.path is not None:
            _check_dump_tail(self._universe, self.path)
        self._atoms = self._universe.atoms
        if select:
            try:
                self._atoms = self._universe.select_atoms(select)
            except Exception as exc:  # MDAnalysis' SelectionError (and ValueError for malformed strings)
                raise InvalidInputError(f"The selection {select!r} is not valid MDAnalysis selection syntax: {exc}. "
                                        f"See MDAnalysis' selection language (e.g. select='name C*').") from None
            if len(self._atoms) == 0:
                raise EmptyNetworkError(
                    f"The selection {select!r} matches none of the {len(self._universe.atoms)} atoms"
                    + (f" of {self.path!r}" if self.path else "")
                    + f". Atom names present: {_atom_names(self._universe)}."
                )
        self.closed = False

    def __len__(self) -> int:
        return len(self._universe.trajectory)

    def read_frame(self, index: int) -> Frame:
        with _quiet():
            self._universe.trajectory[index]
        return frame_from_atomgroup(self._atoms, **self._options)

    def close(self) -> None:
        if not self.closed:
            with contextlib.suppress(Exception), _quiet():
                self._universe.trajectory.close()
        self.closed = True


def _check_dump_tail(universe, path) -> None:
    """CorruptFileError when a LAMMPS dump ends in a cut-off frame: MDAnalysis indexes only the complete frames and
    would silently drop it (a run killed mid-write), so the "last frame" read would be an earlier one."""
    traj = universe.trajectory
    offsets = getattr(traj, "_offsets", None)
    if type(traj).__name__ != "DumpReader" or not offsets:
        return
    with __import__("builtins").open(path, "rb") as fh:
        fh.seek(int(offsets[-1]))
        tail = fh.read()
    lines = tail.splitlines()
    try:
        n = int(lines[3])
    except (IndexError, ValueError):
        return
    extra = lines[9 + n:]
    if any(line.strip() for line in extra):
        raise CorruptFileError(
            f"The LAMMPS dump {path!r} ends in an incomplete frame after its {len(offsets)} complete ones ("
            f"{len(extra)} lines of a frame cut off mid-write?). Remove the partial frame, or restore the file."
        )


def _atom_names(universe) -> str:
    """Up to 10 distinct atom names of a universe (for messages), or a note that it has none."""
    try:
        names = sorted(set(universe.atoms.names.tolist()))
    except Exception:  # a topology without names (MDAnalysis' NoDataError)
        return "none (the topology has no atom names)"
    return str(names[:10]) + (" ..." if len(names) > 10 else "")


def _collect_leaked_handles() -> None:
    """Close the file objects a failed MDAnalysis open left behind (now, quietly, not at a random later gc)."""
    import gc
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        gc.collect()
