"""Reader for everything mdtraj reads (HDF5, DCD, XTC, TRR, NetCDF, PDB, binpos, ...).

mdtraj works in nanometres; gelnet keeps the file's numbers as they are (no unit
conversion), so radii given with ``radius=`` must be in nm too.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from typing import Any

import numpy as np

from ..box import Box
from ..errors import CorruptFileError, InvalidInputError, MissingDependencyError
from ..frame import Frame
from ._common import resolve_box, resolve_radius, type_table
from ._registry import register_reader, require

__all__ = ["frame_from_mdtraj", "MDTrajReader"]

_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def _md():
    return require("mdtraj", "mdtraj", "Reading this format through mdtraj")


@contextlib.contextmanager
def _quiet():
    with warnings.catch_warnings():
        # MDAnalysis/mdtraj warn with stacklevels that point into the caller, so a module filter misses them:
        # ignore everything, but only around the calls into the library
        warnings.simplefilter("ignore")
        yield


def _sniff_hdf5(head: bytes) -> bool:
    return head[:8] == _HDF5_MAGIC


def _names(topology, how: str) -> np.ndarray:
    if how == "element":
        return np.array([a.element.symbol if a.element is not None else a.name for a in topology.atoms], dtype=str)
    if how == "residue":
        return np.array([a.residue.name for a in topology.atoms], dtype=str)
    return np.array([a.name for a in topology.atoms], dtype=str)


def frame_from_mdtraj(traj: Any, index: int = 0, radius=None, *, box=None, open: bool = False,  # noqa: A002
                      types_from: str = "name") -> Frame:
    """Convert frame ``index`` of an ``mdtraj.Trajectory`` into a Frame.

    Parameters
    ----------
    traj : mdtraj.Trajectory
    index : int
    radius : float, mapping type name -> float, or (N,) array
        Required: mdtraj topologies carry no radii. Same unit as the file (nm).
    box : Box or six numbers, keyword-only
    open : bool, keyword-only
        Open boundaries for files without a unit cell.
    types_from : {"name", "element", "residue"}, keyword-only
        Which atom label gives the type names (default the atom name).

    Returns
    -------
    Frame
        The unit-cell vectors (rows) become a Box via :meth:`Box.from_vectors`; a
        general cell is rotated into HOOMD's orientation and the same rotation is
        applied to the positions. ``time`` is mdtraj's (ps).
    """
    func = "frame_from_mdtraj"
    names = _names(traj.topology, types_from)
    pos = np.asarray(traj.xyz[index], dtype=np.float64)
    radii = resolve_radius(radius, names, func)
    if radii is None:
        raise InvalidInputError(
            "mdtraj topologies carry no particle radii. Pass radius= (a float, or a mapping type name -> radius in "
            f"the file's unit, nm for mdtraj; the types here are {sorted(set(names.tolist()))})."
        )
    gbox = resolve_box(box, func)
    if gbox is None and traj.unitcell_vectors is not None:
        vec = np.asarray(traj.unitcell_vectors[index], dtype=np.float64)
        if np.all(np.isfinite(vec)) and abs(np.linalg.det(vec)) > 0:
            gbox, rot = Box.from_vectors(vec)
            if not np.array_equal(rot, np.eye(3)):
                pos = pos @ rot.T
    if gbox is None:
        if not open:
            raise InvalidInputError(
                "This file has no unit cell. Pass box= (a gelnet.Box or [Lx, Ly, Lz, xy, xz, yz]) for a periodic "
                "system, or open=True for open boundaries."
            )
        gbox = Box.bounding(pos) if len(pos) else Box(1.0, 1.0, 1.0, periodic=(False, False, False))
    typeid, types = type_table(names)
    time = float(traj.time[index]) if traj.time is not None and len(traj.time) > index else 0.0
    return Frame(pos, radii, gbox, typeid=typeid, types=types, step=int(index), time=time)


@register_reader("mdtraj", extensions=("h5", "hdf5", "lh5", "binpos", "hoomdxml", "dtr", "netcdf"), sniff=_sniff_hdf5)
class MDTrajReader:
    """Reader through ``mdtraj.load`` (the whole trajectory is loaded on open, as mdtraj does).

    Options (keyword-only): ``topology`` (passed as ``top=``), ``radius``, ``box``,
    ``open``, ``types_from``, ``stride``, ``atom_indices``, and other ``mdtraj.load``
    keywords. ``step`` of each Frame is its index in the loaded trajectory.
    """

    def __init__(self, source, *, topology=None, radius=None, box=None, open: bool = False,  # noqa: A002
                 types_from: str = "name", **load_kwargs):
        md = _md()
        self._options = dict(radius=radius, box=box, open=open, types_from=types_from)
        if type(source).__module__.startswith("mdtraj"):
            self.path = None
            self._traj = source
        else:
            self.path = os.fspath(source)
            if topology is not None:
                load_kwargs["top"] = os.fspath(topology) if isinstance(topology, (str, os.PathLike)) else topology
            try:
                with _quiet():
                    self._traj = md.load(self.path, **load_kwargs)
            except (FileNotFoundError, PermissionError):
                raise
            except ImportError as exc:  # a format's own dependency, imported inside mdtraj (not one require covers)
                pkg = {"tables": "tables", "netCDF4": "netCDF4"}.get(exc.name or "", exc.name or "tables")
                raise MissingDependencyError(
                    f"mdtraj needs the optional package {pkg!r} to read {self.path!r} ({exc}). "
                    f"Install it with: pip install {pkg}"
                ) from exc
            except Exception as exc:
                _collect_leaked_handles()  # mdtraj leaves the file open when its parser fails
                raise CorruptFileError(
                    f"mdtraj could not read {self.path!r}: {type(exc).__name__}: {exc}. Formats without a topology "
                    f"(DCD, XTC, ...) need topology=."
                ) from exc
        self.closed = False

    def __len__(self) -> int:
        return int(self._traj.n_frames)

    def read_frame(self, index: int) -> Frame:
        return frame_from_mdtraj(self._traj, index, **self._options)

    def close(self) -> None:
        self.closed = True


def _collect_leaked_handles() -> None:
    """Close the file objects a failed mdtraj open left behind (now, quietly, not at a random later gc)."""
    import gc
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        gc.collect()
