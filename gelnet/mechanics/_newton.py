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
import scipy.sparse as sp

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
    polish = _Polish(x, radii, box, potential, force_energy, build_pairs, skin, max_move, log)
    while polish.fnow > fmax:
        if polish.n_iter >= max_iter:
            polish.reason = "max_iter"
            break
        if not polish.iterate():
            break
    fnow = polish.fnow
    return dict(
        converged=fnow <= fmax,
        energy=float(polish.E),
        max_force=fnow,
        n_iter=polish.n_iter,
        n_factor=polish.n_factor,
        n_rebuilds=polish.n_rebuilds,
        n_corrected=polish.n_corrected,
        reason=polish.reason if fnow > fmax else "converged",
        pairs=(polish.pi, polish.pj),
    )


class _Polish:
    """State of :func:`newton_polish`: positions, pair list, forces, shift, trust radius and counters."""

    def __init__(self, x, radii, box, potential, force_energy, build_pairs, skin, max_move, log):
        self.x, self.radii, self.box, self.potential, self.log = x, radii, box, potential, log
        self.force_energy, self.build_pairs = force_energy, build_pairs
        self.fixed = fixed = not callable(build_pairs)
        if max_move is None:
            max_move = 0.25 * skin if np.isfinite(skin) else 0.1 * float(radii.min())
        self.max_move = max_move
        self.half_skin2 = (0.5 * skin) ** 2 if not fixed else np.inf
        self.n_rebuilds = 0
        if fixed:
            self.pi, self.pj = build_pairs
        else:
            self.pi, self.pj = build_pairs(x)
            self.n_rebuilds += 1
        self.x_ref = x.copy()
        self.F, self.E = force_energy(x, self.pi, self.pj)
        self.fnow = _max_norm(self.F)
        self.n_iter = self.n_factor = self.n_corrected = 0
        self.eye = sp.eye_array(3 * len(x), format="csc")
        self.mu_rel = 1e-10
        self.radius = max_move
        self.reason = "converged"
        self.n_damped = 0
        self.sliding = False  # the last step needed the corrector: a mechanism is sliding, follow it (full radius)

    def evaluate(self, y):
        """Forces and energy at y with the pair list it needs (rebuilt past skin/2); None where pairs overlap exactly."""
        if not self.fixed and ((y - self.x_ref) ** 2).sum(axis=1).max() > self.half_skin2:
            p = self.build_pairs(y)
        else:
            p = (self.pi, self.pj)
        try:
            Fy, Ey = self.force_energy(y, *p)
        except ZeroDivisionError:  # two centres coincide: a far too long step
            return None
        if not np.isfinite(Ey):
            return None
        return Fy, Ey, p

    def iterate(self) -> bool:
        """One Newton step (predictor, corrector, trust radius, shift); False when none is accepted."""
        self.n_iter += 1
        H = _pair_hessian(self.x, self.pi, self.pj, self.radii, self.box, self.potential).tocsc()
        scale = float(np.abs(H.diagonal()).mean()) or 1.0
        F, E = self.F, self.E
        fnorm = float(np.sqrt((F * F).sum()))
        e_tol = 1e3 * np.finfo(float).eps * max(abs(E), 1.0)  # round-off level of the energy
        self._corrector = None
        corrected_before = self.n_corrected
        found = self._find_step(H, scale, fnorm, e_tol)
        if found is None:
            return False
        y, t, step, F2, E2, p2 = found
        # a mechanism is sliding when the last step needed the corrector, or when damping alone has been creeping
        # (3 steps in a row at mu >= 1e-6): then steps go to the full radius and the corrector bends them
        self.n_damped = self.n_damped + 1 if self.mu_rel >= _MU_CREEP else 0
        self.sliding = self.n_corrected > corrected_before or self.n_damped >= _CREEP_STEPS
        if t < 1.0 or step > 0.9 * self.radius:  # the step used the trust radius: let it grow
            self.radius = min(2.0 * self.radius, _RADIUS_GROWTH * self.max_move)
        self.x[:] = y
        if p2[0] is not self.pi:
            self.pi, self.pj = p2
            self.x_ref = self.x.copy()
            self.n_rebuilds += 1
        self.F, self.E = F2, E2
        self.fnow = _max_norm(F2)
        if self.log is not None:
            self.log(dict(iteration=self.n_iter, energy=float(E2), max_force=self.fnow, mu=self.mu_rel,
                          radius=self.radius, corrected=self.n_corrected, factorisations=self.n_factor))
        # full steps: go back towards pure Newton; damped ones keep the shift
        if t == 1.0:
            self.mu_rel = max(1e-10, self.mu_rel * 0.1)
        return True

    def _find_step(self, H, scale, fnorm, e_tol):
        """Shifted Newton predictors, raising the shift until one is accepted: (y, t, step, F, E, pairs) or None."""
        F = self.F
        n_trust = 0
        while True:
            if self.mu_rel > 1e2:
                self.reason = "no descent"
                return None
            try:
                fac = factorize(H + (self.mu_rel * scale) * self.eye)
            except RuntimeError:  # exactly singular: raise the shift
                self.mu_rel *= 100.0
                continue
            self.n_factor += 1
            dx = fac.solve_checked(F.ravel()).reshape(-1, 3)
            slope = -float((F * dx).sum())  # directional derivative of E along dx
            if not np.all(np.isfinite(dx)) or slope >= 0.0:  # not a descent direction
                self.mu_rel *= 100.0
                continue
            step = _max_norm(dx)
            if step > self.radius and n_trust < (0 if self.sliding else _TRUST_TRIES):
                # a step longer than the radius comes from soft modes: damp them (raise mu) before shortening the
                # whole step, which would also shorten its stiff part
                n_trust += 1
                self.mu_rel = max(self.mu_rel * 10.0, 1e-8)
                continue
            found = self._line_search(H, scale, dx, step, slope, fnorm, e_tol)
            if found is not None:
                return found
            self.radius = self.max_move
            self.mu_rel *= 100.0

    def _line_search(self, H, scale, dx, step, slope, fnorm, e_tol):
        """The predictor ``dx`` scaled to the trust radius, bent by the corrector, the radius halved on rejection."""
        E = self.E
        for _ in range(_HALVINGS):
            t = min(1.0, self.radius / step) if step > 0 else 1.0
            y = self.x + t * dx
            trial = self.evaluate(y)
            if trial is not None:
                F2, E2, p2 = trial
                if E2 <= E + 1e-4 * t * slope or (abs(E2 - E) <= e_tol and float(np.sqrt((F2 * F2).sum())) < fnorm):
                    return y, t, step, F2, E2, p2
                # the straight step is not accepted: follow the curved valley with chord corrector steps
                bent = self._correct(H, scale, y, F2, fnorm, e_tol)
                if bent is not None:
                    self.n_corrected += 1
                    return (bent[0], t, step) + bent[1:]
            self.radius = 0.5 * self.radius
        return None

    def _correct(self, H, scale, y, F2, fnorm, e_tol):
        """Up to three chord corrector steps from ``y`` on (H + 1e-4 mean|diag H| I); (y, F, E, pairs) if accepted."""
        if self._corrector is None:
            try:
                self._corrector = factorize(H + (_MU_CORRECTOR * scale) * self.eye)
                self.n_factor += 1
            except RuntimeError:
                self._corrector = False
        if not self._corrector:
            return None
        E = self.E
        trial = None
        for _c in range(_CORRECTOR_STEPS):
            dc = self._corrector.solve_checked(F2.ravel()).reshape(-1, 3)
            cm = _max_norm(dc)
            y = y + (min(1.0, self.radius / cm) if cm > 0 else 1.0) * dc
            trial = self.evaluate(y)
            if trial is None:
                break
            F2, E2, p2 = trial
        if trial is not None and (E2 < E or (abs(E2 - E) <= e_tol and float(np.sqrt((F2 * F2).sum())) < fnorm)):
            return y, F2, E2, p2
        return None
