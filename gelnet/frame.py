"""Frames: one configuration of particles in a box."""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ._validation import check_array, check_float, check_int
from .box import Box
from .errors import EmptyNetworkError, InvalidInputError

__all__ = ["Frame"]


def _frozen(arr):
    if arr is None:
        return None
    arr = np.array(arr, copy=True)  # own the memory so nobody can mutate it behind our back
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Frame:
    """One immutable configuration: positions, radii and box, plus optional per-particle data.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres; stored as float64 (float32 input is converted).
    radii : (N,) array_like or float
        Particle radii (> 0), same length unit as ``positions``. A scalar applies to all.
    box : Box
        Simulation box, or an open bounding region for confocal data.
    typeid : (N,) int array, optional
        Index into ``types`` per particle. Defaults to all 0.
    types : sequence of str, optional
        Type names. Defaults to ``("A",)`` or one name per typeid.
    ids : (N,) int array, optional
        Stable particle identifiers, used to match particles across frames. Defaults
        to ``0 .. N-1``. Must be unique.
    step, time : int, float
        Timestep and simulation/experiment time.
    strain : float
        Accumulated shear strain gamma. HOOMD flips the tilt at |xy| > 1/2, so the
        strain is carried here, apart from the box tilt.
    images : (N, 3) int array, optional
        Periodic images (unwrapped = positions + box.matrix @ images).
    velocities : (N, 3) array_like, optional

    Notes
    -----
    All arrays are copied, converted to float64 / int64 and made read-only. The frame
    validates shapes, finiteness and radii on construction so that downstream
    analysis never sees NaN coordinates.
    """

    positions: np.ndarray
    radii: np.ndarray
    box: Box
    typeid: np.ndarray = field(default=None, kw_only=True)
    types: tuple = field(default=None, kw_only=True)
    ids: np.ndarray = field(default=None, kw_only=True)
    step: int = field(default=0, kw_only=True)
    time: float = field(default=0.0, kw_only=True)
    strain: float = field(default=0.0, kw_only=True)
    images: np.ndarray = field(default=None, kw_only=True)
    velocities: np.ndarray = field(default=None, kw_only=True)

    def __post_init__(self):
        f = "Frame"
        if not isinstance(self.box, Box):
            raise InvalidInputError(f"The 'box' parameter of Frame must be a gelnet.Box. Got {type(self.box).__name__} instead.")
        pos = check_array(self.positions, "positions", f, shape=(None, 3))
        n = len(pos)
        if np.isscalar(self.radii) or np.ndim(self.radii) == 0:
            if self.radii is None:
                raise InvalidInputError(
                    "The 'radii' parameter of Frame is missing. Give a radius per particle or one float; readers of "
                    "formats without radii take radius= (a float or a mapping type name -> radius)."
                )
            radii = np.full(n, check_float(self.radii, "radii", f, low=0.0, low_inclusive=False))
        else:
            radii = check_array(self.radii, "radii", f, shape=(n,))
        if n and not np.all(radii > 0):
            bad = np.flatnonzero(~(radii > 0))
            raise InvalidInputError(
                f"The 'radii' parameter of Frame must be > 0 for every particle. Found {len(bad)} radii <= 0 "
                f"(first: particle {bad[0]} with radius {radii[bad[0]]:g}); a GSD file without 'diameter' needs radius=."
            )
        if self.typeid is None:
            typeid = np.zeros(n, dtype=np.int64)
        else:
            typeid = check_array(self.typeid, "typeid", f, shape=(n,), dtype=np.int64)
        ntypes = int(typeid.max()) + 1 if n else 1
        if self.types is None:
            types = ("A",) if ntypes == 1 else tuple(chr(ord("A") + k) if k < 26 else f"T{k}" for k in range(ntypes))
        else:
            if isinstance(self.types, (str, bytes)):
                raise InvalidInputError(f"The 'types' parameter of Frame must be a sequence of type names, e.g. "
                                        f"('S', 'L'). Got the string {self.types!r}.")
            types = tuple(str(t) for t in self.types)
            if not all(types) or len(set(types)) != len(types):
                raise InvalidInputError(f"The 'types' parameter of Frame must hold distinct, non-empty type names "
                                        f"(typeid indexes them; GSD cannot store others). Got {list(types)}.")
        if n and (typeid.min() < 0 or typeid.max() >= len(types)):
            raise InvalidInputError(
                f"The 'typeid' parameter of Frame must index 'types' ({len(types)} names). "
                f"Got values in [{typeid.min()}, {typeid.max()}] instead."
            )
        if self.ids is None:
            ids = np.arange(n, dtype=np.int64)
        else:
            ids = check_array(self.ids, "ids", f, shape=(n,), dtype=np.int64)
            srt = np.sort(ids)
            if n > 1 and np.any(srt[1:] == srt[:-1]):
                raise InvalidInputError("The 'ids' parameter of Frame must be unique per particle. Found duplicated ids.")
        images = None if self.images is None else check_array(self.images, "images", f, shape=(n, 3), dtype=np.int64)
        vel = None if self.velocities is None else check_array(self.velocities, "velocities", f, shape=(n, 3))
        step = check_int(int(self.step) if isinstance(self.step, (np.integer,)) else self.step, "step", f)
        object.__setattr__(self, "positions", _frozen(pos.astype(np.float64, copy=False)))
        object.__setattr__(self, "radii", _frozen(radii.astype(np.float64, copy=False)))
        object.__setattr__(self, "typeid", _frozen(typeid))
        object.__setattr__(self, "types", types)
        object.__setattr__(self, "ids", _frozen(ids))
        object.__setattr__(self, "images", _frozen(images))
        object.__setattr__(self, "velocities", _frozen(vel))
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "time", check_float(self.time, "time", f))
        object.__setattr__(self, "strain", check_float(self.strain, "strain", f))

    # ------------------------------------------------------------------
    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return len(self.positions)

    def __len__(self) -> int:
        return self.n_particles

    @property
    def type_names(self) -> np.ndarray:
        """(N,) array of each particle's type name."""
        return np.asarray(self.types, dtype=object)[self.typeid].astype(str)

    @property
    def unwrapped_positions(self) -> np.ndarray:
        """Positions with images applied (positions themselves if no images were stored)."""
        if self.images is None:
            return np.array(self.positions)
        return self.box.unwrap(self.positions, self.images)

    def replace(self, **changes: Any) -> "Frame":
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def select(self, mask) -> "Frame":
        """The sub-frame of particles where ``mask`` (bool (N,) or index array) holds; ids are kept."""
        idx = np.asarray(mask)
        if idx.dtype == bool:
            if idx.shape != (self.n_particles,):
                raise InvalidInputError(
                    f"The 'mask' parameter of Frame.select must be a bool array of shape ({self.n_particles},). "
                    f"Got shape {idx.shape} instead."
                )
            idx = np.flatnonzero(idx)
        elif idx.dtype.kind not in "iu" or idx.ndim != 1:
            raise InvalidInputError(f"The 'mask' parameter of Frame.select must be a bool array of shape "
                                    f"({self.n_particles},) or a 1-D array of particle indices. Got {mask!r}.")
        elif idx.size and (idx.min() < -self.n_particles or idx.max() >= self.n_particles):
            raise InvalidInputError(f"Frame.select: index {int(idx.max() if idx.max() >= self.n_particles else idx.min())} "
                                    f"is out of range for a frame of {self.n_particles} particles.")
        elif len(np.unique(idx % max(self.n_particles, 1))) != len(idx):
            raise InvalidInputError("Frame.select: the indices repeat a particle; a frame holds each particle once.")

        def take(a):
            return None if a is None else a[idx]

        return Frame(
            self.positions[idx],
            self.radii[idx],
            self.box,
            typeid=self.typeid[idx],
            types=self.types,
            ids=self.ids[idx],
            step=self.step,
            time=self.time,
            strain=self.strain,
            images=take(self.images),
            velocities=take(self.velocities),
        )

    def drop_types(self, names) -> "Frame":
        """The frame without particles whose type name is in ``names`` (e.g. solvent)."""
        names = {names} if isinstance(names, str) else set(names)
        keep = ~np.isin(self.type_names, list(names))
        return self.select(keep)

    def __repr__(self) -> str:
        return (
            f"Frame(n_particles={self.n_particles}, types={self.types}, box={self.box!r}, step={self.step}, "
            f"strain={self.strain:g})"
        )


def require_particles(frame: Frame, func: str) -> None:
    """Raise EmptyNetworkError for a frame without particles."""
    if frame.n_particles == 0:
        raise EmptyNetworkError(f"{func} got an empty frame (0 particles); check the reader's type filter and frame index.")


def _is_mapping(x) -> bool:
    return isinstance(x, Mapping)


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)
