"""Newton polishing of a nearly relaxed configuration: sparse Hessian, SuperLU, damped line search.

Used by :func:`gelnet.mechanics.minimize` (``polish="newton"``) after a coarse FIRE stage.
The pair list is fixed between rebuilds (pairs within range + skin; those beyond the range
contribute nothing), the Hessian of the *total* energy is the sparse central-force Hessian of
:mod:`._elastic` over the pairs inside the range, and each step solves

    (H + mu I) dx = F,        F = -grad E,

with SuperLU (COLAMD ordering). ``mu`` starts at ``1e-10 mean|diag H|`` (a shift that makes the
exactly singular H of translations, isolated and dangling particles factorisable: F has no
component along exact zero modes, so the shift does not change the step there) and is raised
Levenberg-Marquardt style when a step is rejected. A step whose largest particle displacement
exceeds the trust radius (``max_move`` to start, doubled after a full first-try step at the
radius up to 8 ``max_move``, halved after backtracking) raises ``mu`` by 10 (up to 4 times)
before it is shortened, so soft modes are damped rather than the whole step. Steps are
accepted by a backtracking (Armijo) test on the energy; when the energy change is
below its round-off (the last steps to max|F| ~ 1e-8 change E by ~1e-16 relative) a step is
accepted if it lowers the force norm instead.
"""

from __future__ import annotations

import numpy as np

from ._elastic import assemble_hessian

__all__ = ["newton_polish"]

#: Raises of mu (x10) per step before a step longer than the trust radius is shortened instead.
_TRUST_TRIES = 4
#: Consecutive steps with max|F| > 10 x its start after which Newton hands its configuration back to FIRE.
_HIGH_STEPS = 20
#: The trust radius grows from max_move up to this multiple of it (pair lists are rebuilt as needed).
_RADIUS_GROWTH = 8.0


def _pair_hessian(x, pi, pj, radii, box, potential):
    """Sparse Hessian (3N x 3N) of sum_pairs U over the pairs with a non-zero U' or U''."""
    vec = box.minimum_image(x[pj] - x[pi])
    r = np.sqrt(np.einsum("bk,bk->b", vec, vec))
    ai, aj = radii[pi], radii[pj]
    _, dU, d2U = potential.derivatives(r - ai - aj, ai, aj)
    dU = np.asarray(dU, dtype=np.float64)
    d2U = np.asarray(d2U, dtype=np.float64)
    keep = (dU != 0.0) | (d2U != 0.0)
    vec, r, dU, d2U = vec[keep], r[keep], dU[keep], d2U[keep]
    n = vec / r[:, None]
    nn = n[:, :, None] * n[:, None, :]
    t = dU / r
    blocks = d2U[:, None, None] * nn + t[:, None, None] * (np.eye(3)[None] - nn)
    return assemble_hessian(pi[keep], pj[keep], blocks, len(x))


def newton_polish(x, *, radii, box, potential, force_energy, build_pairs, skin, fmax, max_iter=60, max_move=None):
    """Newton iterations from ``x`` (modified in place) until max_i |F_i| <= fmax.

    Parameters
    ----------
    x : (N, 3) float64, modified in place
    radii : (N,) float64
    box : Box
    potential : PairPotential (total energy, numpy ``derivatives`` used for the Hessian)
    force_energy : callable (x, i, j) -> (F (N, 3), E)
    build_pairs : callable x -> (i, j), or a tuple (i, j)
        A callable returns the candidate pairs within range + skin (free bonds, rebuilt as
        needed); a tuple is a fixed pair list (``network=``).
    skin : float
        Rebuild the pair list when a particle has moved more than skin / 2 since the last build.
    fmax : float
    max_iter : int
        Newton steps (each one factorisation, plus one per rejected step).
    max_move : float, optional
        Largest displacement of a particle in one step (default skin / 4).

    Returns
    -------
    dict with keys converged, energy, max_force, n_iter, n_factor, n_rebuilds, reason
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    fixed = not callable(build_pairs)
    if max_move is None:
        max_move = 0.25 * skin if np.isfinite(skin) else 0.1 * float(radii.min())
    half_skin2 = (0.5 * skin) ** 2 if not fixed else np.inf
    n_rebuilds = 0
    if fixed:
        pi, pj = build_pairs
    else:
        pi, pj = build_pairs(x)
        n_rebuilds += 1
    x_ref = x.copy()
    F, E = force_energy(x, pi, pj)
    fnow = f_start = float(np.sqrt((F * F).sum(axis=1).max()))
    n_iter = n_factor = 0
    m = 3 * len(x)
    eye = sp.eye_array(m, format="csc")
    mu_rel = 1e-10
    n_high = 0
    radius = max_move
    reason = "converged"
    while fnow > fmax:
        if n_iter >= max_iter:
            reason = "max_iter"
            break
        n_iter += 1
        H = _pair_hessian(x, pi, pj, radii, box, potential).tocsc()
        scale = float(np.abs(H.diagonal()).mean()) or 1.0
        fnorm = float(np.sqrt((F * F).sum()))
        # round-off level of the energy: sum of |U| times a few ulp
        e_tol = 1e3 * np.finfo(float).eps * max(abs(E), 1.0)
        accepted = False
        n_trust = 0
        while not accepted:
            if mu_rel > 1e2:
                reason = "no descent"
                break
            try:
                lu = spla.splu(H + (mu_rel * scale) * eye, permc_spec="COLAMD")
            except RuntimeError:  # exactly singular: raise the shift
                mu_rel *= 100.0
                continue
            n_factor += 1
            dx = lu.solve(F.ravel()).reshape(-1, 3)
            if not np.all(np.isfinite(dx)):
                mu_rel *= 100.0
                continue
            slope = -float((F * dx).sum())  # directional derivative of E along dx
            if slope >= 0.0:  # not a descent direction (H + mu I indefinite)
                mu_rel *= 100.0
                continue
            step = float(np.sqrt((dx * dx).sum(axis=1).max()))
            if step > radius and n_trust < _TRUST_TRIES:
                # trust region: a step longer than the radius comes from soft modes; damp them (raise mu)
                # instead of shortening the whole step, which would also shorten its stiff part
                n_trust += 1
                mu_rel = max(mu_rel * 10.0, 1e-8)
                continue
            t = min(1.0, radius / step) if step > 0 else 1.0
            at_radius = t < 1.0 or step > 0.9 * radius
            for trial in range(12):
                y = x + t * dx
                if fixed is False and ((y - x_ref) ** 2).sum(axis=1).max() > half_skin2:
                    pi2, pj2 = build_pairs(y)
                else:
                    pi2, pj2 = pi, pj
                F2, E2 = force_energy(y, pi2, pj2)
                if E2 <= E + 1e-4 * t * slope or (
                    abs(E2 - E) <= e_tol and float(np.sqrt((F2 * F2).sum())) < fnorm
                ):
                    accepted = True
                    break
                t *= 0.5
            if not accepted:
                mu_rel *= 100.0
        if not accepted:
            break
        # trust radius: grows after a first-try step that reached it, shrinks after backtracking
        if trial == 0 and at_radius:
            radius = min(2.0 * radius, _RADIUS_GROWTH * max_move)
        elif trial > 0:
            radius = max(0.5 * radius, max_move)
        x[:] = y
        if pi2 is not pi:
            pi, pj = pi2, pj2
            x_ref = x.copy()
            n_rebuilds += 1
        F, E = F2, E2
        fnow = float(np.sqrt((F * F).sum(axis=1).max()))
        n_high = n_high + 1 if fnow > 10.0 * f_start else 0
        if n_high >= _HIGH_STEPS:
            # the energy fell but the forces stayed high: the network is restructuring (negative curvature
            # along the path), outside Newton's basin. FIRE goes on from here (every accepted step lowered
            # the energy, so nothing is lost).
            reason = "restructuring"
            break
        # full steps: go back towards pure Newton; damped ones keep the shift
        mu_rel = max(1e-10, mu_rel * 0.1) if t == 1.0 else mu_rel
    return dict(
        converged=fnow <= fmax,
        energy=float(E),
        max_force=fnow,
        n_iter=n_iter,
        n_factor=n_factor,
        n_rebuilds=n_rebuilds,
        reason=reason if fnow > fmax else "converged",
        pairs=(pi, pj),
    )
