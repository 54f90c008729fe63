"""Seeded random placement of spheres without overlaps (random sequential addition on a cell list)."""

from __future__ import annotations

import numpy as np

from .._validation import check_array, check_choice, check_float, check_int, check_rng
from ..errors import GelnetError

__all__ = ["random_placement"]


class PlacementError(GelnetError, RuntimeError):
    """Random sequential addition could not place every particle (the packing is too dense)."""


def random_placement(
    L: float,
    radii,
    *,
    min_gap: float = 0.0,
    seed=None,
    max_attempts: int = 1000,
    method: str = "numba",
) -> np.ndarray:
    r"""Place spheres of the given radii in a periodic cube of edge ``L`` without overlaps.

    Random sequential addition: the particles are placed in order of decreasing radius (large first,
    so that the hard-to-fit spheres see an empty box); each trial position is uniform in the box and
    accepted when every surface gap to the spheres already placed is at least ``min_gap``:

    .. math:: |\mathbf r_i - \mathbf r_j|_{\rm min.\,image} - (a_i + a_j) \ge h_{\min}.

    Parameters
    ----------
    L : float
        Cube edge; positions lie in [-L/2, L/2)^3 (HOOMD's box centred at 0).
    radii : (N,) array_like
        Radii (> 0), in any order; the output follows this order.
    min_gap : float
        Smallest allowed surface gap h_min (>= 0).
    seed : None, int or numpy.random.Generator
        Controls every trial position.
    max_attempts : int
        Trials per particle before :class:`PlacementError` (the RSA jamming limit is phi ~ 0.38).
    method : {"numba", "python"}
        "numba": cell list of cells >= 2 a_max + h_min thick, O(N) per sweep. "python": the O(N^2)
        numpy reference, testing each trial against every placed sphere. Both consume the same
        random stream and give identical positions.

    Returns
    -------
    (N, 3) float64 positions.

    Notes
    -----
    Cost: O(N) trials on average at phi = 0.2 (acceptance > 60 %), each checking ~27 cells; 10^4
    bimodal spheres at phi = 0.2 take well under a second (docs/sim.md).

    Examples
    --------
    >>> pos = random_placement(20.0, np.r_[np.full(50, 1.0), np.full(5, 2.0)], seed=1)
    >>> pos.shape
    (55, 3)
    """
    f = "random_placement"
    L = check_float(L, "L", f, low=0.0, low_inclusive=False)
    radii = check_array(radii, "radii", f, shape=(None,))
    if radii.size and not np.all(radii > 0):
        raise PlacementError("The 'radii' parameter of random_placement must be > 0 for every particle.")
    min_gap = check_float(min_gap, "min_gap", f, low=0.0)
    max_attempts = check_int(max_attempts, "max_attempts", f, low=1)
    check_choice(method, "method", f, ("numba", "python"))
    rng = check_rng(seed, f)
    n = len(radii)
    order = np.argsort(-radii, kind="stable")
    r_sorted = np.ascontiguousarray(radii[order])
    out = np.zeros((n, 3))
    placed = 0
    # random stream consumed in blocks of trial positions; both methods take trials in the same order
    block = max(1024, 2 * n)
    attempts = 0
    while placed < n:
        trials = (rng.random((block, 3)) - 0.5) * L
        if method == "numba":
            from ._place_kernel import rsa_numba

            placed, used, fails = rsa_numba(out, r_sorted, placed, trials, L, min_gap, max_attempts, attempts)
        else:
            placed, used, fails = _rsa_python(out, r_sorted, placed, trials, L, min_gap, max_attempts, attempts)
        attempts = fails
        if attempts >= max_attempts:
            phi = float(np.sum(4 / 3 * np.pi * radii**3) / L**3)
            raise PlacementError(
                f"random_placement placed {placed} of {n} spheres (phi = {phi:.3f}) and then failed {max_attempts} "
                "times in a row; lower phi or min_gap, or raise max_attempts."
            )
    pos = np.empty_like(out)
    pos[order] = out
    return pos


def _rsa_python(out, radii, placed, trials, L, min_gap, max_attempts, attempts):
    n = len(radii)
    used = 0
    for t in range(len(trials)):
        if placed == n or attempts >= max_attempts:
            break
        x = trials[t]
        used += 1
        d = out[:placed] - x
        d -= L * np.rint(d / L)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        if placed == 0 or np.all(r - radii[:placed] - radii[placed] >= min_gap):
            out[placed] = x
            placed += 1
            attempts = 0
        else:
            attempts += 1
    return placed, used, attempts
