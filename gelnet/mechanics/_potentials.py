"""Pair potentials on the surface gap h = r - (a_i + a_j), with analytic first and second derivatives.

Every potential implements :class:`PairPotential`: ``derivatives(h, ai, aj)`` returns
``(U, dU, d2U)`` arrays, derivatives taken with respect to the centre distance r
(equal to those with respect to h, since h = r - a_i - a_j). ``range`` is the largest
gap at which a pair interacts (None: unbounded, only usable with a given network).

Built-in potentials also describe themselves to the numba force kernel of
:func:`gelnet.mechanics.minimize` through ``_terms()``: a list of
``(code, p0, p1, p2, p3)`` tuples (code 0 Morse, 1 harmonic spring, 2 harmonic repulsion).
"""

from __future__ import annotations

import abc

import numpy as np

from .._validation import check_float
from ..errors import InvalidInputError

__all__ = ["PairPotential", "Morse", "HarmonicSpring", "HarmonicRepulsion", "SumPotential"]


class PairPotential(abc.ABC):
    """Interface of a central pair potential U_ij(h) on the surface gap.

    Subclasses implement :meth:`derivatives` (vectorised over pairs) and may set
    :attr:`range`. Potentials add: ``Morse() + HarmonicRepulsion(k=1e4)``.
    """

    #: Largest gap h at which pairs interact (None = unbounded).
    range: float | None = None

    @abc.abstractmethod
    def derivatives(self, h, ai, aj) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(U, dU/dr, d2U/dr2)`` for gaps ``h`` and radii ``ai``, ``aj`` (broadcast arrays, float64)."""

    def energy(self, h, ai, aj) -> np.ndarray:
        """U(h) alone."""
        return self.derivatives(h, ai, aj)[0]

    def __add__(self, other: "PairPotential") -> "SumPotential":
        if not isinstance(other, PairPotential):
            return NotImplemented
        return SumPotential(self, other)

    def _terms(self):  # pragma: no cover - overridden by built-ins
        return None


class Morse(PairPotential):
    r"""Size-weighted Morse attraction on the surface gap (the paper's depletion potential).

    .. math::

        U_{ij}(h) = U_0^{ij}\left[e^{-2\kappa h} - 2 e^{-\kappa h}\right],\qquad
        U_0^{ij} = D_0 \frac{a_i + a_j}{2}\ \text{(size weighted) or } D_0,

        U' = 2\kappa U_0 (e^{-\kappa h} - e^{-2\kappa h}),\qquad
        U'' = 2\kappa^2 U_0 (2 e^{-2\kappa h} - e^{-\kappa h}).

    The minimum is ``-U0`` at contact (h = 0) with stiffness ``U''(0) = 2 kappa^2 U0``;
    the inflection (largest attractive force) is at ``h = ln 2 / kappa``.

    Parameters
    ----------
    D0 : float, default 1.2
        Well depth in energy units (the paper: 12 kT with kT = 0.1). With
        ``size_weighted`` the radii enter as the frame holds them, so the paper's
        U0_SS = D0, U0_SL = 1.5 D0, U0_LL = 2 D0 need radii in units of a_S
        (a_S = 1, a_L = 2: gelnet's scenes). Data in other length units (confocal
        micrometres, a_S = 0.5 µm) gives U0_SS = D0 a_S and a range 3/kappa in those
        units: rescale it to a_S = 1 first, or choose D0 and kappa for its units.
    kappa : float, default 60
        Inverse range in 1 / length (kappa a_S = 60 in the paper).
    size_weighted : bool, keyword-only, default True
        U0_ij = D0 (a_i + a_j) / 2; otherwise U0 = D0 for every pair.
    cutoff : float or None, keyword-only
        Gap beyond which U = U' = U'' = 0. None means the paper's contact range
        ``3 / kappa`` (0.05 a_S at kappa = 60), which is then also the default bond
        threshold of :func:`shear_modulus` and the interaction range of
        :func:`minimize`, so that a quenched frame is in force balance for exactly
        the bonds whose modulus is measured.
    shift : bool, keyword-only, default False
        Subtract U(cutoff) inside the cutoff so that the energy is continuous.
        Forces and stiffnesses are unchanged (the force jumps at the cutoff either way).

    Examples
    --------
    >>> import numpy as np
    >>> m = Morse(D0=1.0, kappa=60.0)
    >>> U, dU, d2U = m.derivatives(np.array([0.0]), 1.0, 1.0)
    >>> float(U[0]), float(dU[0]), float(d2U[0])
    (-1.0, 0.0, 7200.0)
    """

    def __init__(self, D0: float = 12 * 0.1, kappa: float = 60.0, *, size_weighted: bool = True, cutoff=None, shift=False):
        self.D0 = check_float(D0, "D0", "Morse", low=0.0, low_inclusive=False)
        self.kappa = check_float(kappa, "kappa", "Morse", low=0.0, low_inclusive=False)
        self.size_weighted = bool(size_weighted)
        self.cutoff = check_float(cutoff, "cutoff", "Morse", low=0.0, low_inclusive=False, allow_none=True)
        self.shift = bool(shift)
        self.range = self.cutoff if self.cutoff is not None else 3.0 / self.kappa

    def depth(self, ai, aj) -> np.ndarray:
        """U0_ij per pair."""
        ai = np.asarray(ai, dtype=np.float64)
        aj = np.asarray(aj, dtype=np.float64)
        return self.D0 * (ai + aj) / 2.0 if self.size_weighted else self.D0 * np.ones(np.broadcast(ai, aj).shape)

    def derivatives(self, h, ai, aj):
        h = np.asarray(h, dtype=np.float64)
        u0 = self.depth(ai, aj)
        k = self.kappa
        inside = h <= self.range
        hh = np.where(inside, h, self.range)  # avoid overflow far outside
        e1 = np.exp(-k * hh)
        e2 = e1 * e1
        U = u0 * (e2 - 2.0 * e1)
        if self.shift:
            ec = np.exp(-k * self.range)
            U = U - u0 * (ec * ec - 2.0 * ec)
        dU = 2.0 * k * u0 * (e1 - e2)
        d2U = 2.0 * k * k * u0 * (2.0 * e2 - e1)
        z = np.zeros_like(U)
        return np.where(inside, U, z), np.where(inside, dU, z), np.where(inside, d2U, z)

    def stiffness(self, ai=1.0, aj=1.0) -> float:
        """Contact stiffness U''(0) = 2 kappa^2 U0_ij."""
        return float(2.0 * self.kappa**2 * self.depth(ai, aj))

    def _terms(self):
        shift = 1.0 if self.shift else 0.0
        return [(0, self.D0, self.kappa, 1.0 if self.size_weighted else 0.0, shift, self.range)]

    def __repr__(self) -> str:
        return (
            f"Morse(D0={self.D0:g}, kappa={self.kappa:g}, size_weighted={self.size_weighted}, "
            f"cutoff={self.cutoff}, shift={self.shift})"
        )


class HarmonicSpring(PairPotential):
    r"""A harmonic spring on the gap: U = k/2 (h - h0)^2 (tests and spring networks).

    Parameters
    ----------
    k : float, default 1
        Spring constant (energy / length^2).
    rest : "contact" or float, default "contact"
        Rest gap h0: "contact" is h0 = 0 (rest length a_i + a_j); a float is a gap.
    cutoff : float or None, keyword-only
        Gap beyond which the spring is cut (needed by :func:`minimize` with free
        bonds; a given network ignores ranges only through this cutoff).
    """

    def __init__(self, k: float = 1.0, rest="contact", *, cutoff=None):
        self.k = check_float(k, "k", "HarmonicSpring", low=0.0, low_inclusive=False)
        if isinstance(rest, str):
            if rest != "contact":
                raise InvalidInputError(
                    f"The 'rest' parameter of HarmonicSpring must be 'contact' or a float. Got {rest!r} instead."
                )
            self.rest = 0.0
        else:
            self.rest = check_float(rest, "rest", "HarmonicSpring")
        self.cutoff = check_float(cutoff, "cutoff", "HarmonicSpring", allow_none=True)
        self.range = self.cutoff

    def derivatives(self, h, ai, aj):
        h = np.asarray(h, dtype=np.float64)
        shape = np.broadcast(h, ai, aj).shape
        x = np.broadcast_to(h - self.rest, shape)
        U = 0.5 * self.k * x * x
        dU = self.k * x
        d2U = np.full(shape, self.k)
        if self.cutoff is not None:
            inside = np.broadcast_to(h <= self.cutoff, shape)
            U, dU, d2U = (np.where(inside, a, 0.0) for a in (U, dU, d2U))
        return np.array(U, dtype=np.float64), np.array(dU, dtype=np.float64), np.array(d2U, dtype=np.float64)

    def _terms(self):
        return [(1, self.k, self.rest, 0.0, 0.0, np.inf if self.cutoff is None else self.cutoff)]

    def __repr__(self) -> str:
        return f"HarmonicSpring(k={self.k:g}, rest={self.rest:g}, cutoff={self.cutoff})"


class HarmonicRepulsion(PairPotential):
    r"""Contact repulsion U = k/2 h^2 for overlapping pairs (h < 0), zero otherwise.

    Used by :func:`minimize` to stiffen cores beyond the Morse wall (the simulations'
    core-modified DPD plays this role). ``range`` is 0.
    """

    def __init__(self, k: float = 1.0e4):
        self.k = check_float(k, "k", "HarmonicRepulsion", low=0.0, low_inclusive=False)
        self.range = 0.0

    def derivatives(self, h, ai, aj):
        h = np.asarray(h, dtype=np.float64)
        shape = np.broadcast(h, ai, aj).shape
        hn = np.broadcast_to(np.minimum(h, 0.0), shape)
        over = hn < 0
        return (
            np.array(0.5 * self.k * hn * hn),
            np.array(self.k * hn),
            np.where(over, self.k, 0.0).astype(np.float64),
        )

    def _terms(self):
        return [(2, self.k, 0.0, 0.0, 0.0, 0.0)]

    def __repr__(self) -> str:
        return f"HarmonicRepulsion(k={self.k:g})"


class SumPotential(PairPotential):
    """The sum of pair potentials; its range is the largest of theirs (None if any is None)."""

    def __init__(self, *parts: PairPotential):
        flat = []
        for p in parts:
            if not isinstance(p, PairPotential):
                raise InvalidInputError(
                    f"SumPotential takes PairPotential instances. Got {type(p).__name__} instead."
                )
            flat.extend(p.parts if isinstance(p, SumPotential) else [p])
        self.parts = tuple(flat)
        ranges = [p.range for p in self.parts]
        self.range = None if any(r is None for r in ranges) else max(ranges)

    def derivatives(self, h, ai, aj):
        out = [np.zeros(np.broadcast(h, ai, aj).shape) for _ in range(3)]
        for p in self.parts:
            for acc, v in zip(out, p.derivatives(h, ai, aj)):
                acc += v
        return tuple(out)

    def _terms(self):
        terms = []
        for p in self.parts:
            t = p._terms()
            if t is None:
                return None
            terms.extend(t)
        return terms

    def __repr__(self) -> str:
        return " + ".join(repr(p) for p in self.parts)


def finite_derivatives(potential, h, ai, aj, i, j, func: str):
    """``potential.derivatives(h, ai, aj)`` as float64 arrays, or InvalidInputError naming the first pair whose
    energy or derivatives overflow float64 (a deep overlap in a stiff potential: Morse's exp(2 kappa |h|))."""
    with np.errstate(over="ignore", invalid="ignore"):
        U, dU, d2U = (np.asarray(x, dtype=np.float64) for x in potential.derivatives(h, ai, aj))
        bad = ~(np.isfinite(U) & np.isfinite(dU) & np.isfinite(d2U))
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        hk = float(np.asarray(h, dtype=np.float64).ravel()[k]) if np.ndim(h) else float(h)
        raise InvalidInputError(
            f"{func}: pair ({int(np.ravel(i)[k])}, {int(np.ravel(j)[k])}) overlaps by h = {hk:.4g}, where {potential!r} "
            f"overflows float64 ({int(bad.sum())} such pair(s)); the frame is far outside the potential's range. "
            f"Separate the particles first (minimize under a softer potential, e.g. Morse(kappa=10), then this "
            f"one) or check the radii and units."
        )
    return U, dU, d2U


def check_potential(potential, func: str) -> PairPotential:
    if not isinstance(potential, PairPotential):
        raise InvalidInputError(
            f"The 'potential' parameter of {func} must be a gelnet.mechanics.PairPotential (e.g. Morse()). "
            f"Got {type(potential).__name__} instead."
        )
    return potential
