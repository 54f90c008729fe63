"""Simulation boxes: HOOMD's six numbers, the box matrix, minimum images and wrapping."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validation import check_array, check_float
from .errors import InvalidInputError

__all__ = ["Box"]


#: Box lengths gelnet accepts: far beyond any physical unit choice, and small enough that volumes, widths and
#: cross products stay finite in float64.
LENGTH_RANGE = (1e-100, 1e100)
#: Largest |tilt factor| (HOOMD keeps |xy| <= 0.5 and carries the strain separately).
MAX_TILT = 1e6


@dataclass(frozen=True, eq=False)
class Box:
    r"""A triclinic simulation box in HOOMD-blue's convention.

    The box vectors are the columns of :attr:`matrix`::

        a1 = (Lx, 0, 0)
        a2 = (xy Ly, Ly, 0)
        a3 = (xz Lz, yz Lz, Lz)

    and a point ``r`` has fractional coordinates ``s = matrix^{-1} r`` with the box
    spanning ``s in [-1/2, 1/2)`` on every axis (HOOMD's origin at the centre).

    Parameters
    ----------
    Lx, Ly, Lz : float
        Edge lengths (> 0). For open boundaries they describe the bounding region.
    xy, xz, yz : float
        Tilt factors (dimensionless, HOOMD's definition).
    periodic : tuple of 3 bool, keyword-only
        Periodicity per axis of the *fractional* coordinates. Confocal data has
        ``(False, False, False)``: nothing wraps and no minimum image is taken.
    origin : (3,) array, keyword-only
        Centre of the box. HOOMD boxes are centred at 0; a bounding region built by
        :meth:`bounding` is centred on the data.

    Notes
    -----
    Minimum images use rounding of fractional coordinates. This returns the shortest
    image of any vector whose shortest image is shorter than half the smallest
    perpendicular width (:attr:`widths`), which is why analyses refuse boxes narrower
    than twice their interaction range.

    Examples
    --------
    >>> box = Box(10, 10, 10, xy=0.5)
    >>> box.matrix[:, 1]
    array([ 5., 10.,  0.])
    >>> box.minimum_image([[9.0, 0.0, 0.0]])
    array([[-1.,  0.,  0.]])
    """

    Lx: float
    Ly: float
    Lz: float
    xy: float = 0.0
    xz: float = 0.0
    yz: float = 0.0
    periodic: tuple = field(default=(True, True, True), kw_only=True)
    origin: np.ndarray = field(default=None, kw_only=True)

    def __post_init__(self):
        for name in ("Lx", "Ly", "Lz"):
            value = check_float(getattr(self, name), name, "Box", low=0.0, low_inclusive=False)
            if not LENGTH_RANGE[0] <= value <= LENGTH_RANGE[1]:
                raise InvalidInputError(
                    f"The {name!r} parameter of Box must be within [{LENGTH_RANGE[0]:g}, {LENGTH_RANGE[1]:g}] (beyond, "
                    f"volumes and widths overflow float64). Got {value!r} instead; check the units."
                )
            object.__setattr__(self, name, value)
        for name in ("xy", "xz", "yz"):
            object.__setattr__(self, name, check_float(getattr(self, name), name, "Box", low=-MAX_TILT,
                                                       high=MAX_TILT))
        per = self.periodic
        if isinstance(per, (bool, np.bool_)):
            per = (bool(per),) * 3
        try:
            items = tuple(per) if not isinstance(per, (str, bytes)) else None
        except TypeError:
            items = None
        if items is None or len(items) != 3 or not all(isinstance(p, (bool, np.bool_)) for p in items):
            raise InvalidInputError(
                f"The 'periodic' parameter of Box must be a bool or 3 bools (e.g. (False, False, False) for confocal "
                f"data). Got {self.periodic!r} instead."
            )
        per = tuple(bool(p) for p in items)
        object.__setattr__(self, "periodic", per)
        origin = np.zeros(3) if self.origin is None else check_array(self.origin, "origin", "Box", shape=(3,))
        origin = np.array(origin, dtype=np.float64)
        origin.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        m = np.array(
            [
                [self.Lx, self.xy * self.Ly, self.xz * self.Lz],
                [0.0, self.Ly, self.yz * self.Lz],
                [0.0, 0.0, self.Lz],
            ]
        )
        m.setflags(write=False)
        inv = np.linalg.inv(m)
        inv.setflags(write=False)
        object.__setattr__(self, "_matrix", m)
        object.__setattr__(self, "_inverse", inv)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def cube(cls, L: float, *, periodic=(True, True, True)) -> "Box":
        """A cubic box of edge ``L``."""
        return cls(L, L, L, periodic=periodic)

    @classmethod
    def from_matrix(cls, matrix, *, periodic=(True, True, True), origin=None) -> "Box":
        """A box from a 3x3 upper-triangular matrix whose columns are the box vectors.

        Raises InvalidInputError if the matrix is not upper triangular (rotate the
        system first with :meth:`from_vectors`).
        """
        m = check_array(matrix, "matrix", "Box.from_matrix", shape=(3, 3))
        scale = max(np.abs(m).max(), 1e-300)
        if abs(m[1, 0]) > 1e-10 * scale or abs(m[2, 0]) > 1e-10 * scale or abs(m[2, 1]) > 1e-10 * scale:
            raise InvalidInputError(
                "The 'matrix' parameter of Box.from_matrix must be upper triangular (columns a1 along x, a2 in the "
                "xy plane). Use Box.from_vectors for general lattice vectors; it also returns the rotation to apply "
                "to positions."
            )
        Lx, Ly, Lz = m[0, 0], m[1, 1], m[2, 2]
        return cls(Lx, Ly, Lz, m[0, 1] / Ly, m[0, 2] / Lz, m[1, 2] / Lz, periodic=periodic, origin=origin)

    @classmethod
    def from_vectors(cls, vectors, *, periodic=(True, True, True)) -> tuple["Box", np.ndarray]:
        """A box from three lattice vectors given as **rows** (MDAnalysis, mdtraj, LAMMPS restart files).

        Returns ``(box, rotation)``: a general cell is rotated so that a1 lies along x
        and a2 in the xy plane, as HOOMD requires; apply ``positions @ rotation.T`` to
        the coordinates. For cells already in that orientation ``rotation`` is the
        identity.

        Raises InvalidInputError for left-handed or degenerate cells.
        """
        v = check_array(vectors, "vectors", "Box.from_vectors", shape=(3, 3))
        a, b, c = v
        vol = float(np.dot(a, np.cross(b, c)))
        if not vol > 0:
            raise InvalidInputError(
                f"The 'vectors' parameter of Box.from_vectors must span a right-handed cell of positive volume. "
                f"Got a cell of volume {vol:g}: check the vector order and units."
            )
        Lx = np.linalg.norm(a)
        ahat = a / Lx
        bx = float(np.dot(b, ahat))
        Ly = float(np.linalg.norm(np.cross(ahat, b)))
        cx = float(np.dot(c, ahat))
        cy = (float(np.dot(b, c)) - bx * cx) / Ly
        Lz = float(np.sqrt(max(np.dot(c, c) - cx * cx - cy * cy, 0.0)))
        box = cls(Lx, Ly, Lz, bx / Ly, cx / Lz, cy / Lz, periodic=periodic)
        # rotation R with R @ v_old = v_new for each lattice vector: R = M_new M_old^{-1}
        rot = box.matrix @ np.linalg.inv(v.T)
        if np.allclose(rot, np.eye(3), atol=1e-12):
            rot = np.eye(3)
        return box, rot

    @classmethod
    def from_lengths_angles(cls, lengths, angles, *, periodic=(True, True, True)) -> "Box":
        """A box from edge lengths (a, b, c) and angles (alpha, beta, gamma) in degrees.

        This is MDAnalysis's ``dimensions`` (and the PDB CRYST1 record), whose cell has
        a along x and b in the xy plane, so no rotation of positions is needed.
        """
        a, b, c = check_array(lengths, "lengths", "Box.from_lengths_angles", shape=(3,))
        al, be, ga = np.deg2rad(check_array(angles, "angles", "Box.from_lengths_angles", shape=(3,)))
        if min(a, b, c) <= 0:
            raise InvalidInputError(
                f"The 'lengths' parameter of Box.from_lengths_angles must be three floats > 0. "
                f"Got {list(lengths)!r} instead (a file without a unit cell has no box: pass box=)."
            )
        # Snap angles within rounding of 90 degrees so that orthorhombic cells stay exactly orthorhombic.
        cos = lambda x: 0.0 if abs(x - np.pi / 2) < 1e-9 else float(np.cos(x))  # noqa: E731
        ca, cb, cg = cos(al), cos(be), cos(ga)
        sg = float(np.sin(ga))
        Lx = a
        xyL = b * cg
        Ly = b * sg
        xzL = c * cb
        yzL = c * (ca - cb * cg) / sg
        Lz2 = c * c - xzL * xzL - yzL * yzL
        if not Lz2 > 0:
            raise InvalidInputError(
                f"The 'angles' parameter of Box.from_lengths_angles does not describe a valid cell. Got {list(angles)!r}."
            )
        Lz = np.sqrt(Lz2)
        return cls(Lx, Ly, Lz, xyL / Ly, xzL / Lz, yzL / Lz, periodic=periodic)

    @classmethod
    def bounding(cls, positions, *, padding: float = 0.0) -> "Box":
        """An open (non-periodic) box that encloses ``positions`` plus ``padding`` on every side."""
        pos = check_array(positions, "positions", "Box.bounding", shape=(None, 3))
        padding = check_float(padding, "padding", "Box.bounding", low=0.0)
        if len(pos) == 0:
            raise InvalidInputError("Box.bounding needs at least one position to bound. Got an empty array.")
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            lo, hi = pos.min(axis=0) - padding, pos.max(axis=0) + padding
            extent = np.maximum(hi - lo, 1e-9 * max(1.0, float(np.abs(pos).max())))
            origin = lo / 2 + hi / 2  # (lo + hi) / 2 overflows for |x| near the float64 maximum
        if not (np.all(np.isfinite(extent)) and np.all(np.isfinite(origin))):
            raise InvalidInputError(
                f"Box.bounding: the positions span {extent.tolist()} (up to |x| = {float(np.abs(pos).max()):.3g}), "
                "more than float64 can hold as a box. Check the units (scale=) or give box=."
            )
        return cls(*extent, periodic=(False, False, False), origin=origin)

    # ------------------------------------------------------------------ properties
    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64, columns are the box vectors a1, a2, a3."""
        return self._matrix

    @property
    def inverse(self) -> np.ndarray:
        """(3, 3) float64, the inverse of :attr:`matrix`."""
        return self._inverse

    @property
    def volume(self) -> float:
        """Box volume Lx Ly Lz."""
        return self.Lx * self.Ly * self.Lz

    @property
    def is_orthorhombic(self) -> bool:
        """True when all tilt factors are zero."""
        return self.xy == 0 and self.xz == 0 and self.yz == 0

    @property
    def is_periodic(self) -> bool:
        """True when any axis is periodic."""
        return any(self.periodic)

    @property
    def widths(self) -> np.ndarray:
        """(3,) perpendicular distances between opposite faces (V / |a_j x a_k|)."""
        m = self._matrix
        a1, a2, a3 = m[:, 0], m[:, 1], m[:, 2]
        v = self.volume
        return np.array(
            [v / np.linalg.norm(np.cross(a2, a3)), v / np.linalg.norm(np.cross(a3, a1)), v / np.linalg.norm(np.cross(a1, a2))]
        )

    def to_hoomd(self) -> list[float]:
        """``[Lx, Ly, Lz, xy, xz, yz]`` as gsd and HOOMD-blue store it."""
        return [self.Lx, self.Ly, self.Lz, self.xy, self.xz, self.yz]

    def to_lengths_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Edge lengths (a, b, c) and angles (alpha, beta, gamma) in degrees (MDAnalysis ``dimensions``)."""
        a1, a2, a3 = self._matrix.T
        lengths = np.array([np.linalg.norm(a1), np.linalg.norm(a2), np.linalg.norm(a3)])

        def angle(u, v):
            c = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
            return np.rad2deg(np.arccos(np.clip(c, -1.0, 1.0)))

        return lengths, np.array([angle(a2, a3), angle(a1, a3), angle(a1, a2)])

    def to_vectors(self) -> np.ndarray:
        """The box vectors as **rows** (MDAnalysis ``triclinic_dimensions``, mdtraj ``unitcell_vectors``)."""
        return self._matrix.T.copy()

    # ------------------------------------------------------------------ geometry
    def fractional(self, positions) -> np.ndarray:
        """Fractional coordinates ``s = M^{-1} (r - origin)``; the box spans ``[-1/2, 1/2)``."""
        pos = np.asarray(positions, dtype=np.float64)
        return (pos - self.origin) @ self._inverse.T

    def cartesian(self, fractional) -> np.ndarray:
        """Inverse of :meth:`fractional`."""
        return np.asarray(fractional, dtype=np.float64) @ self._matrix.T + self.origin

    def minimum_image(self, vectors) -> np.ndarray:
        """Minimum-image separation vectors (N, 3) under the periodic axes.

        Non-periodic axes are left alone. Correct for vectors whose shortest image is
        shorter than half of ``min(widths)``.
        """
        v = np.asarray(vectors, dtype=np.float64)
        if not self.is_periodic:
            return v.copy()
        s = v @ self._inverse.T
        for k in range(3):
            if self.periodic[k]:
                s[..., k] -= np.rint(s[..., k])
        return s @ self._matrix.T

    def wrap(self, positions, *, return_images: bool = False):
        """Wrap positions into the box along its periodic axes.

        Returns the wrapped (N, 3) positions and, with ``return_images``, the (N, 3)
        int images ``n`` such that ``unwrapped = wrapped + matrix @ n``.
        """
        pos = check_array(positions, "positions", "Box.wrap", finite=False)
        if pos.ndim == 0 or pos.shape[-1] != 3:
            raise InvalidInputError(f"The 'positions' parameter of Box.wrap must have shape (..., 3). Got shape "
                                    f"{pos.shape} instead.")
        s = self.fractional(pos)
        images = np.zeros(s.shape, dtype=np.int64)
        for k in range(3):
            if self.periodic[k]:
                shift = np.floor(s[..., k] + 0.5)
                s[..., k] -= shift
                images[..., k] = shift.astype(np.int64)
                # rounding at the upper face: keep s in [-1/2, 1/2)
                edge = s[..., k] >= 0.5
                s[..., k][edge] -= 1.0
                images[..., k][edge] += 1
        wrapped = self.cartesian(s)
        return (wrapped, images) if return_images else wrapped

    def unwrap(self, positions, images) -> np.ndarray:
        """``positions + matrix @ images`` for (N, 3) int images."""
        return np.asarray(positions, dtype=np.float64) + np.asarray(images, dtype=np.float64) @ self._matrix.T

    def sheared(self, xy: float) -> "Box":
        """The same box with its tilt factor set to ``xy`` (other numbers unchanged).

        This is how HOOMD's Lees-Edwards runs describe the box. It is an affine simple
        shear of the lattice only when ``yz == 0``; use :meth:`apply_shear` to deform a
        general triclinic box by a strain increment.
        """
        return Box(self.Lx, self.Ly, self.Lz, xy, self.xz, self.yz, periodic=self.periodic, origin=self.origin)

    def apply_shear(self, gamma: float) -> "Box":
        """The box deformed by simple shear ``x -> x + gamma y``: matrix ``F M`` with ``F = I + gamma e_x e_y^T``.

        Changes ``xy`` by ``gamma`` and ``xz`` by ``gamma * yz`` (zero for HOOMD's usual
        shear boxes); positions deform with ``positions @ F.T``.
        """
        g = check_float(gamma, "gamma", "Box.apply_shear")
        return Box(
            self.Lx, self.Ly, self.Lz, self.xy + g, self.xz + g * self.yz, self.yz, periodic=self.periodic, origin=self.origin
        )

    # ------------------------------------------------------------------ dunder
    def __eq__(self, other) -> bool:
        if not isinstance(other, Box):
            return NotImplemented
        return (
            self.to_hoomd() == other.to_hoomd()
            and self.periodic == other.periodic
            and np.array_equal(self.origin, other.origin)
        )

    def __hash__(self) -> int:
        return hash((tuple(self.to_hoomd()), self.periodic, tuple(self.origin)))

    def __repr__(self) -> str:
        tilt = "" if self.is_orthorhombic else f", xy={self.xy:g}, xz={self.xz:g}, yz={self.yz:g}"
        per = "" if self.periodic == (True, True, True) else f", periodic={self.periodic}"
        org = "" if not np.any(self.origin) else f", origin={self.origin.tolist()}"
        return f"Box(Lx={self.Lx:g}, Ly={self.Ly:g}, Lz={self.Lz:g}{tilt}{per}{org})"

    def isclose(self, other: "Box", *, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
        """True when two boxes agree to tolerance (used by reader round-trip tests)."""
        return (
            np.allclose(self.matrix, other.matrix, rtol=rtol, atol=atol)
            and self.periodic == other.periodic
            and np.allclose(self.origin, other.origin, rtol=rtol, atol=atol)
        )
