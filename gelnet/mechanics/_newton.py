"""Newton polishing of a nearly relaxed configuration: symmetric SuperLU, trust radius, chord corrector.

Used by :func:`gelnet.mechanics.minimize` (``polish="newton"``) after a coarse FIRE stage.
The pair list is fixed between rebuilds (pairs within range + skin; those beyond the range
contribute nothing), the Hessian of the *total* energy is the sparse central-force Hessian of
:mod:`._elastic` over the pairs inside the range, and each step solves

    (H + mu I) dx = F,        F = -grad E,

with SuperLU in symmetric mode (:mod:`._sparse`: 14x faster than the general COLAMD LU at 16k
particles, and its pivots count the negative eigenvalues of H + mu I). ``mu`` starts at
``1e-10 mean|diag H|`` (a shift that makes the exactly singular H of translations, isolated and
dangling particles factorisable: F has no component along exact zero modes, so the shift does not
change the step there); a step that is not a descent direction or finds no lower energy raises it
by 100 (Levenberg-Marquardt), a full step lowers it by 10. (Negative pivots at such tiny shifts
are mostly round-off on the zero modes: at 16k, 278 at 1e-10 and 6 at 1e-8 where the inertia count
of H itself finds 6, so they do not gate the step; the energy test does.)

**Curvilinear steps.** A gel below the rigidity threshold (mean coordination < 6, as the
simulated gels are) has floppy mechanisms: motions that cost no energy to first order but bend
a curved valley, along which the remaining forces slide whole branches. A straight Newton step
along a mechanism stretches the stiff bonds to second order (a 1e-2 step on a bond of length 2
and stiffness 1e4 gives forces ~ 0.3), so straight steps must stay tiny and Newton creeps (this
stalled the 16k quench). Each step is therefore a *predictor* (the shifted Newton step, scaled
to the trust radius) followed, when the predictor alone is not accepted, by up to three *chord
corrector* steps ``(H + 1e-4 mean|diag H| I) dc = F(y)`` on the factorisation of the same H:
the corrector relaxes the stiff bonds the predictor stretched while barely moving along the soft
directions (their shift is large), so the compound step follows the valley. A step is accepted
when the energy falls (an Armijo test for the predictor alone; below the energy's round-off, a
lower force norm); the trust radius (largest particle displacement, from ``max_move``) doubles
after an accepted step that used it, up to 8 ``max_move``, and halves after a rejection.

Near a minimum a predictor longer than the radius first raises mu (x10, up to 4 times) so that
soft modes are damped rather than the whole step (this keeps Newton in the minimum FIRE was
heading for: without it a 2k gel took 48 steps to a different minimum instead of 6). While a
mechanism slides — the last step needed the corrector, or three steps in a row needed
mu >= 1e-6 (damped creeping) — predictors go straight to the radius and the corrector bends them.
"""

from __future__ import annotations

import numpy as np

from ._elastic import assemble_hessian
from ._sparse import factorize

__all__ = ["newton_polish"]


#: Shift of the chord corrector (relative): stiff modes get Newton steps, soft ones (eigenvalues below it) barely move.
_MU_CORRECTOR = 1e-4
#: Chord corrector steps per trial.
_CORRECTOR_STEPS = 3
#: The trust radius grows from max_move up to this multiple of it (pair lists are rebuilt as needed).
_RADIUS_GROWTH = 8.0
#: Trust-radius halvings per step before the shift is raised instead.
_HALVINGS = 12
#: Raises of mu (x10) per step before a step longer than the trust radius is scaled to it instead.
_TRUST_TRIES = 4
#: Consecutive steps at a shift >= _MU_CREEP (relative) that count as creeping along a mechanism.
_MU_CREEP = 1e-6
_CREEP_STEPS = 3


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


def _max_norm(d):
    return float(np.sqrt((d * d).sum(axis=1).max()))


def newton_polish(
    x, *, radii, box, potential, force_energy, build_pairs, skin, fmax, max_iter=300, max_move=None, log=None
):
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
        Newton steps (each one Hessian, one or two factorisations, more after rejections).
    max_move : float, optional
        Initial trust radius: largest displacement of a particle in one step (default skin / 4).
    log : callable, optional
        Called after each accepted step with a dict (iteration, energy, max_force, mu, radius,
        corrected, factorisations).

    Returns
    -------
    dict with keys converged, energy, max_force, n_iter, n_factor, n_rebuilds, n_corrected, reason
    """
    import scipy.sparse as sp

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
    fnow = _max_norm(F)
    n_iter = n_factor = n_corrected = 0
    m = 3 * len(x)
    eye = sp.eye_array(m, format="csc")
    mu_rel = 1e-10
    radius = max_move
    reason = "converged"
    n_damped = 0
    sliding = False  # the last step needed the corrector: a mechanism is sliding, follow it with full-radius steps

    def evaluate(y):
        """Forces and energy at y with the pair list it needs (rebuilt past skin/2); None where pairs overlap exactly."""
        if not fixed and ((y - x_ref) ** 2).sum(axis=1).max() > half_skin2:
            p = build_pairs(y)
        else:
            p = (pi, pj)
        try:
            Fy, Ey = force_energy(y, *p)
        except ZeroDivisionError:  # two centres coincide: a far too long step
            return None
        if not np.isfinite(Ey):
            return None
        return Fy, Ey, p

    while fnow > fmax:
        if n_iter >= max_iter:
            reason = "max_iter"
            break
        n_iter += 1
        H = _pair_hessian(x, pi, pj, radii, box, potential).tocsc()
        scale = float(np.abs(H.diagonal()).mean()) or 1.0
        fnorm = float(np.sqrt((F * F).sum()))
        e_tol = 1e3 * np.finfo(float).eps * max(abs(E), 1.0)  # round-off level of the energy
        corrector = None
        accepted = False
        n_trust = 0
        corrected_before = n_corrected
        while not accepted:
            if mu_rel > 1e2:
                reason = "no descent"
                break
            try:
                fac = factorize(H + (mu_rel * scale) * eye)
            except RuntimeError:  # exactly singular: raise the shift
                mu_rel *= 100.0
                continue
            n_factor += 1
            dx = fac.solve_checked(F.ravel()).reshape(-1, 3)
            slope = -float((F * dx).sum())  # directional derivative of E along dx
            if not np.all(np.isfinite(dx)) or slope >= 0.0:  # not a descent direction
                mu_rel *= 100.0
                continue
            step = _max_norm(dx)
            if step > radius and n_trust < (0 if sliding else _TRUST_TRIES):
                # a step longer than the radius comes from soft modes: damp them (raise mu) before shortening the
                # whole step, which would also shorten its stiff part
                n_trust += 1
                mu_rel = max(mu_rel * 10.0, 1e-8)
                continue
            for _ in range(_HALVINGS):
                t = min(1.0, radius / step) if step > 0 else 1.0
                y = x + t * dx
                trial = evaluate(y)
                if trial is not None:
                    F2, E2, p2 = trial
                    if E2 <= E + 1e-4 * t * slope or (abs(E2 - E) <= e_tol and float(np.sqrt((F2 * F2).sum())) < fnorm):
                        accepted = True
                        break
                    # the straight step is not accepted: follow the curved valley with chord corrector steps
                    if corrector is None:
                        try:
                            corrector = factorize(H + (_MU_CORRECTOR * scale) * eye)
                            n_factor += 1
                        except RuntimeError:
                            corrector = False
                    if corrector:
                        for _c in range(_CORRECTOR_STEPS):
                            dc = corrector.solve_checked(F2.ravel()).reshape(-1, 3)
                            cm = _max_norm(dc)
                            y = y + (min(1.0, radius / cm) if cm > 0 else 1.0) * dc
                            trial = evaluate(y)
                            if trial is None:
                                break
                            F2, E2, p2 = trial
                        if trial is not None and (
                            E2 < E or (abs(E2 - E) <= e_tol and float(np.sqrt((F2 * F2).sum())) < fnorm)
                        ):
                            accepted = True
                            n_corrected += 1
                            break
                radius = 0.5 * radius
            if not accepted:
                radius = max_move
                mu_rel *= 100.0
        if not accepted:
            break
        # a mechanism is sliding when the last step needed the corrector, or when damping alone has been creeping
        # (3 steps in a row at mu >= 1e-6): then steps go to the full radius and the corrector bends them
        n_damped = n_damped + 1 if mu_rel >= _MU_CREEP else 0
        sliding = n_corrected > corrected_before or n_damped >= _CREEP_STEPS
        if t < 1.0 or step > 0.9 * radius:  # the step used the trust radius: let it grow
            radius = min(2.0 * radius, _RADIUS_GROWTH * max_move)
        x[:] = y
        if p2[0] is not pi:
            pi, pj = p2
            x_ref = x.copy()
            n_rebuilds += 1
        F, E = F2, E2
        fnow = _max_norm(F)
        if log is not None:
            log(dict(iteration=n_iter, energy=float(E), max_force=fnow, mu=mu_rel, radius=radius,
                     corrected=n_corrected, factorisations=n_factor))
        # full steps: go back towards pure Newton; damped ones keep the shift
        if t == 1.0:
            mu_rel = max(1e-10, mu_rel * 0.1)
    return dict(
        converged=fnow <= fmax,
        energy=float(E),
        max_force=fnow,
        n_iter=n_iter,
        n_factor=n_factor,
        n_rebuilds=n_rebuilds,
        n_corrected=n_corrected,
        reason=reason if fnow > fmax else "converged",
        pairs=(pi, pj),
    )
