"""Sparse factorisation of symmetric Hessians: SuperLU in symmetric mode, with its inertia, and a checked fallback.

SuperLU's default (COLAMD column ordering, partial pivoting by rows) treats a symmetric matrix as
a general one. For the 3N x 3N Hessian of a gel its fill is 6x and its time 14x those of SuperLU's
*symmetric mode* (minimum-degree ordering on H + H^T, the same permutation for rows and columns,
diagonal pivots): at 16k particles 3.6 s and 19.5M factor entries against 0.26 s and 3.2M
(docs/design.md). Symmetric mode is an L D L^T factorisation in disguise: U's diagonal is D, so
the number of negative pivots is the number of negative eigenvalues (Sylvester's inertia), for
free. Without pivoting it is stable for positive definite matrices (shifted Hessians of minima)
but not guaranteed for indefinite ones: callers check the residual and switch to the general
factorisation (:meth:`Factor.use_general`) when the symmetric one is not accurate.

(MMD_AT_PLUS_A *without* symmetric mode, the combination in DESIGN.md's pitfalls, is the slow one:
259 s at 16k.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["Factor", "factorize"]


class Factor:
    """A factorised sparse symmetric matrix ``K``: :meth:`solve`, its inertia ``n_negative`` and the pivots.

    Attributes
    ----------
    n_negative : int or None
        Negative pivots of the symmetric factorisation = eigenvalues of K below zero (None when
        only the general factorisation exists).
    pivots : ndarray or None
        The pivots D of the symmetric factorisation (None without it).
    method : str
        "symmetric" or "general": the factorisation :meth:`solve` uses.
    """

    def __init__(self, K, lu_sym, general=True):
        self._K = K
        self._sym = lu_sym
        self._gen = None
        self.pivots = None if lu_sym is None else lu_sym.U.diagonal()
        self.n_negative = None if lu_sym is None else int((self.pivots < 0).sum())
        self.method = "symmetric" if lu_sym is not None else None
        if lu_sym is None and general:
            self.use_general()

    def use_general(self):
        """Switch :meth:`solve` to the general (COLAMD, partial pivoting) LU, factorised on first use."""
        import scipy.sparse.linalg as spla

        if self._gen is None:
            self._gen = spla.splu(self._K, permc_spec="COLAMD")
        self.method = "general"

    def solve(self, b):
        """K^{-1} b with the current factorisation."""
        if self.method is None:
            raise RuntimeError("the symmetric factorisation failed and factorize(general=False) kept no other")
        lu = self._gen if self.method == "general" else self._sym
        return lu.solve(np.asarray(b, dtype=np.float64))

    def solve_checked(self, b, rtol: float = 1e-6):
        """K^{-1} b through the symmetric factorisation, refined once, and by the general LU if its relative residual
        stays above ``rtol`` (diagonal pivots can fail on an indefinite K)."""
        b = np.asarray(b, dtype=np.float64)
        x = self.solve(b)
        if self.method == "symmetric" and not self.residual(x, b) <= rtol:
            x = x + self.solve(b - self._K @ x)
            if not self.residual(x, b) <= rtol:
                self.use_general()
                x = self.solve(b)
        return x

    def residual(self, x, b) -> float:
        """Relative residual ||K x - b|| / ||b||."""
        bn = float(np.linalg.norm(b))
        return float(np.linalg.norm(self._K @ x - b)) / bn if bn > 0 else 0.0


def factorize(K, *, general: bool = True) -> Factor:
    """Factorise the sparse symmetric ``K`` (any scipy sparse format).

    Symmetric-mode SuperLU (fast, and its pivots give the inertia); the general COLAMD LU when that
    fails (an exactly zero or non-finite pivot). Callers check residuals where K may be indefinite
    and call :meth:`Factor.use_general` when the symmetric solve is not accurate enough. Raises
    RuntimeError when K is exactly singular for both (as ``scipy.sparse.linalg.splu`` does).
    ``general=False``: no fallback (an inertia count only needs the symmetric factorisation; then
    ``n_negative`` is None when it failed and :meth:`Factor.solve` is unavailable).
    """
    import scipy.sparse.linalg as spla

    K = K.tocsc()
    try:
        lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    except RuntimeError:
        return Factor(K, None, general)
    d = lu.U.diagonal()
    if not np.all(np.isfinite(d)) or np.any(d == 0.0):
        return Factor(K, None, general)
    return Factor(K, lu)
