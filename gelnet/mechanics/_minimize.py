"""FIRE energy minimisation of a frame under a pair potential, with free (or fixed) bonds."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validation import check_choice, check_float, check_int
from ..errors import InvalidInputError, NotConvergedError
from ..frame import require_particles
from ..lib import numba_threads
from ..io import as_frame
from ._newton import newton_polish
from ._sparse import factorize
from ._potentials import PairPotential, SumPotential, check_potential, finite_derivatives

__all__ = ["minimize", "MinimizeResult", "lowest_eigenvalues"]

_FIRE = dict(n_delay=5, f_inc=1.1, f_dec=0.5, alpha0=0.25, f_alpha=0.99)
_NEWTON_MAX_ITER = 500
_EIG_MAXITER = 100  # ARPACK restarts in lowest_eigenvalues
# empty layout: fire_chunk runs the serial force kernel
_SERIAL = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)), np.empty(0))


@dataclass(frozen=True, eq=False)
class MinimizeResult:
    """Result of :func:`minimize`.

    Attributes
    ----------
    frame : Frame
        The minimised configuration (positions wrapped into the box; images updated when
        the input had images).
    converged : bool
        max_i |F_i| <= fmax.
    max_force : float
        Final largest force norm.
    energy : float
        Final total energy.
    n_steps, n_rebuilds : int
        FIRE steps and neighbour-list rebuilds.
    eigenvalues : (k,) ndarray
        The k lowest eigenvalues of the Hessian of the total energy at the result
        (empty if ``eigenvalues=0``). The three translations give zeros; floppy modes more.
        Above 600 degrees of freedom ARPACK is capped (100 restarts) and may return fewer than k
        (none, on 16k gels with many floppy modes); ``n_negative`` does not depend on them.
    n_negative : int
        Eigenvalues below ``-eig_tol * mean|diag H|`` (a minimum has none): counted from the dense
        spectrum up to 600 degrees of freedom, above by the inertia of a symmetric sparse
        factorisation (:func:`count_below`), which floppy zero modes cannot hide.
    seconds : float
    n_newton : int
        Newton polishing steps (0 with ``polish=None``).
    n_corrected : int
        Newton steps that needed the chord corrector (curved valleys of floppy mechanisms).
    fire_seconds, newton_seconds, eig_seconds : float
        Wall time of the FIRE stage(s) (pair-list rebuilds included), of the Newton polish and of the
        eigenvalue report (``seconds`` is the whole call).
    """

    frame: object = field(repr=False)
    converged: bool
    max_force: float
    energy: float
    n_steps: int
    n_rebuilds: int
    eigenvalues: np.ndarray = field(repr=False)
    n_negative: int
    seconds: float
    n_newton: int = 0
    n_corrected: int = 0
    fire_seconds: float = 0.0
    newton_seconds: float = 0.0
    eig_seconds: float = 0.0

    @property
    def is_minimum(self) -> bool:
        """Converged and no eigenvalue below the tolerance."""
        return self.converged and self.n_negative == 0

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame(
            [
                {
                    "converged": self.converged,
                    "max_force": self.max_force,
                    "energy": self.energy,
                    "n_steps": self.n_steps,
                    "n_rebuilds": self.n_rebuilds,
                    "n_newton": self.n_newton,
                    "n_corrected": self.n_corrected,
                    "n_negative": self.n_negative,
                    "lowest_eigenvalue": float(self.eigenvalues[0]) if len(self.eigenvalues) else np.nan,
                    "seconds": self.seconds,
                    "fire_seconds": self.fire_seconds,
                    "newton_seconds": self.newton_seconds,
                    "eig_seconds": self.eig_seconds,
                }
            ]
        )


def _stiffness(terms, amax):
    k = 0.0
    for code, p0, p1, p2, _p3, _r in terms:
        if code == 0:
            u0 = p0 * amax if p2 else p0
            k = max(k, 2 * p1 * p1 * u0)
        else:
            k = max(k, p0)
    return k


def _pairs(x, box, radii, gap):
    """Pairs i < j with surface gap <= gap (serial numba cell list, minimum image in the frame's box)."""
    from ..topology._contact_kernels import cell_grid
    from ._fire_kernels import neighbor_pairs

    s = box.fractional(x)
    periodic = np.asarray(box.periodic, dtype=np.bool_)
    lo, span, ncell = cell_grid(s, box.matrix, periodic, 2.0 * float(radii.max()) + gap)
    return neighbor_pairs(
        np.ascontiguousarray(s), np.ascontiguousarray(box.matrix, dtype=np.float64), periodic, ncell, lo, span,
        np.ascontiguousarray(radii, dtype=np.float64), float(gap),
    )


def minimize(
    frame,
    *,
    potential: PairPotential,
    repulsion: PairPotential | None = None,
    network=None,
    fmax: float = 1e-8,
    max_steps: int = 200_000,
    dt: float | None = None,
    skin: float | None = None,
    max_move: float | None = None,
    method: str = "numba",
    polish: str | None = "newton",
    polish_fmax: float | None = None,
    eigenvalues: int = 6,
    eig_tol: float = 1e-8,
    check: bool = True,
    threads: int = 1,
    progress: bool = False,
) -> MinimizeResult:
    r"""Minimise E = sum over pairs of U(h) (+ a contact repulsion), bonds free to change: FIRE + Newton.

    Pairs interact when their gap is within the potential's ``range`` (``3/kappa`` for
    ``Morse()``): the pair list is rebuilt from a cell list with a skin whenever a particle
    has moved more than half of it, so bonds form and break during the quench. With
    ``network=`` the bonds are fixed to that network's pairs instead.

    Parameters
    ----------
    frame : Frame
    potential : PairPotential, keyword-only
        Built-in potentials (Morse, HarmonicSpring, HarmonicRepulsion and their sums) run in
        the numba kernel; any other works with ``method="numpy"``.
    repulsion : PairPotential, optional
        Added to ``potential`` (e.g. ``HarmonicRepulsion(k=1e4)``); Morse alone is already
        repulsive at overlap (stiffness 2 kappa^2 U0 at contact).
    network : ContactNetwork, optional
        Fixed bonds (no rebuilds); the potential's cutoff still applies.
    fmax : float, default 1e-8
        Convergence when max_i |F_i| <= fmax (absolute, energy / length).
    max_steps : int, default 200000
    dt : float, optional
        Maximum FIRE time step (unit masses). Default ``0.25 / sqrt(k_max)`` with k_max the
        largest pair stiffness; FIRE starts at dt / 10.
    skin : float, optional
        Neighbour-list skin (default 2 x range, at least 0.01 x the smallest radius: a gel moves
        little between rebuilds, so a wide skin costs few extra pairs and saves rebuilds).
    max_move : float, optional
        Largest displacement of any particle in one step (default skin / 4 with free bonds,
        0.1 x the smallest radius with a fixed network, at most 1.5 / kappa with a Morse term:
        0.1 let a kappa = 100 crystal with overlaps blow up): the step is
        scaled down when FIRE's velocity would move a particle further, which keeps quenches
        of overlapping starts stable.
    method : {"numba", "numpy"}
        Force loop implementation; "numpy" is the reference.
    polish : {"newton", None}, default "newton"
        ``"newton"``: FIRE only to a coarse force level ``polish_fmax``, then Newton steps on the
        sparse Hessian of the total energy (symmetric-mode SuperLU of H + mu I, mu from 1e-10
        mean|diag H|, raised when a step finds no lower energy; a trust radius on the largest
        particle displacement, from ``max_move``; a straight step that is not accepted is bent
        back into the valley by up to three chord corrector steps, which is what lets Newton
        follow the floppy mechanisms of a gel; pair list rebuilt as in FIRE). If Newton fails to
        converge from there (500 steps, or no descent), FIRE resumes from Newton's last point to
        a 10x tighter coarse level and Newton is tried again, down to FIRE alone at ``fmax``.
        ``None``: FIRE all the way.
    polish_fmax : float, optional
        Force level at which FIRE hands over to Newton. Default ``1e-5 f_scale`` with
        ``f_scale = k_max range / 6`` (``kappa U0_max`` for Morse: 1.44e-3 for ``Morse()`` with
        radii 1 and 2).
    eigenvalues : int, default 6
        How many of the lowest Hessian eigenvalues to report (scipy eigsh in shift-invert
        mode about a small negative shift; 0 skips).
    eig_tol : float, default 1e-8
        Relative tolerance (times mean |diag H|) below which an eigenvalue counts as negative.
    check : bool, default True
        Raise NotConvergedError when fmax is not reached in max_steps.
    threads : int, default 1
        Numba threads for the FIRE force loop (``method="numba"``). 1: the serial kernel. More:
        the thread-parallel kernel (fixed blocks of finders, per-pair force slots gathered per
        particle), which gives the same bits for any thread count > 1 (and agrees with the serial
        kernel to round-off). On a machine whose cores are busy with other jobs the parallel
        kernel is many times *slower* (threads wait at each step's barrier), hence the default; on
        a quiet 2-core machine ``threads=2`` makes a 16k force call 1.5x faster.
    progress : bool, default False
        A tqdm bar over the FIRE and Newton steps, with the stage, the largest force and the
        energy (updated at every pair-list rebuild and every Newton step). A 16k gel takes minutes.

    Returns
    -------
    MinimizeResult

    Notes
    -----
    Newton converges quadratically where FIRE converges linearly at a rate set by the softest
    mode: on gelgen gels FIRE alone needs ~1e5 steps to max|F| = 1e-8 at 2k particles, FIRE to
    1.4e-3 plus ~6 Newton steps reaches the same energy (to 1e-15 relative) 6x faster. On a
    simulated 16k gel (floppy: mean coordination 4.9) FIRE alone slides along mechanisms for
    ~10 min before its force drops below 1e-4; FIRE to 1.44e-3 plus ~270 curvilinear Newton
    steps reaches max|F| < 1e-9 in ~4.5 min (docs/mechanics.md). Frames far from a mechanical
    equilibrium (gelgen's 16k gel) restructure during the quench and need many more steps.

    FIRE 2.0 (Guenole et al., Comput. Mater. Sci. 175, 109584 (2020)): semi-implicit
    Euler, velocity mixing ``v <- (1 - alpha) v + alpha |v| F/|F|``, dt grows by 1.1 after 5
    downhill steps up to ``dt``, halves (and v = 0, x backs off half a step) uphill.
    Cost per FIRE step O(n_pairs); per Newton step one or two sparse factorisations of the 3N x 3N
    Hessian (0.3 s each at 16k).

    Examples
    --------
    >>> import gelnet
    >>> from gelnet.mechanics import Morse, minimize
    >>> f = gelnet.Frame([[0, 0, 0], [2.02, 0, 0]], 1.0, gelnet.Box.cube(10))
    >>> res = minimize(f, potential=Morse(D0=1.0, kappa=60.0), eigenvalues=0)
    >>> round(float(res.frame.positions[1, 0] - res.frame.positions[0, 0]), 8)
    2.0
    """
    t0 = time.perf_counter()
    func = "minimize"
    frame = as_frame(frame, func)
    require_particles(frame, func)
    check_potential(potential, func)
    if repulsion is not None:
        check_potential(repulsion, func)
        total = SumPotential(potential, repulsion)
    else:
        total = potential
    fmax = check_float(fmax, "fmax", func, low=0.0, low_inclusive=False)
    max_steps = check_int(max_steps, "max_steps", func, low=0)
    check_choice(method, "method", func, ("numba", "numpy"))
    check_choice(polish, "polish", func, ("newton", None))
    polish_fmax = check_float(polish_fmax, "polish_fmax", func, low=0.0, low_inclusive=False, allow_none=True)
    eigenvalues = check_int(eigenvalues, "eigenvalues", func, low=0)
    eig_tol = check_float(eig_tol, "eig_tol", func, low=0.0)
    threads = check_int(threads, "threads", func, low=1)
    box = frame.box
    radii = np.ascontiguousarray(frame.radii)
    terms = total._terms()
    if method == "numba" and terms is None:
        raise InvalidInputError(
            f"minimize(method='numba') supports the built-in potentials only; got {total!r}. Use method='numpy'."
        )
    rng = total.range
    if network is None and rng is None:
        raise InvalidInputError(
            "minimize with free bonds needs a potential with a finite range (e.g. Morse, or HarmonicSpring(cutoff=...)); "
            "or pass network= to fix the bonds."
        )
    if network is not None and network.n_particles != frame.n_particles:
        raise InvalidInputError(
            f"The 'network' parameter of minimize has {network.n_particles} particles but the frame has {frame.n_particles}."
        )
    if terms is not None:
        terms_arr = np.array(terms, dtype=np.float64).reshape(-1, 6)
        kmax = _stiffness(terms, float(radii.max()))
    else:
        terms_arr = None
        h_probe = np.array([0.0])
        kmax = float(abs(total.derivatives(h_probe, radii.max(), radii.max())[2][0])) or 1.0
    dt_max = check_float(dt, "dt", func, low=0.0, low_inclusive=False, allow_none=True)
    if dt_max is None:
        dt_max = 0.25 / np.sqrt(kmax)
    if skin is None:
        skin = max(2.0 * (rng or 0.0), 0.01 * float(radii.min()))
    skin = check_float(skin, "skin", func, low=0.0, low_inclusive=False)
    max_move = check_float(max_move, "max_move", func, low=0.0, low_inclusive=False, allow_none=True)
    if max_move is None:
        max_move = 0.25 * skin if network is None else 0.1 * float(radii.min())
        if network is not None and terms is not None:
            kappas = [t[2] for t in terms if t[0] == 0]
            if kappas:  # a Morse well is ~1/kappa wide: larger jumps blow stiff, overlapping starts apart
                max_move = min(max_move, 1.5 / max(kappas))
    matrix, inverse = np.ascontiguousarray(box.matrix), np.ascontiguousarray(box.inverse)
    periodic = np.asarray(box.periodic, dtype=np.bool_)
    if network is not None:
        fixed_pairs = (
            np.ascontiguousarray(network.i, dtype=np.int64), np.ascontiguousarray(network.j, dtype=np.int64)
        )
        half_skin2 = np.inf
    else:
        fixed_pairs = None
        half_skin2 = (0.5 * skin) ** 2

    def build_pairs(xx):
        return _pairs(xx, box, radii, rng + skin)

    if method == "numba":
        from ._fire_kernels import fire_chunk, forces, parallel_layout

        def force_energy(xx, i, j):
            out = np.empty_like(xx)
            e = forces(xx, i, j, radii, matrix, inverse, periodic, terms_arr, out)
            return out, float(e)
    else:

        def force_energy(xx, i, j):
            return _forces_numpy(xx, i, j, radii, box, total)

    x = np.array(frame.unwrapped_positions if frame.images is not None else frame.positions, dtype=np.float64)
    # a deep overlap in a stiff potential overflows float64 (Morse: exp(2 kappa |h|)); refuse it before FIRE
    # turns it into NaN positions
    pi0, pj0 = fixed_pairs if fixed_pairs is not None else _pairs(x, box, radii, rng)
    if len(pi0):
        vec0 = box.minimum_image(x[pj0] - x[pi0])
        h0 = np.sqrt(np.einsum("bk,bk->b", vec0, vec0)) - radii[pi0] - radii[pj0]
        finite_derivatives(total, h0, radii[pi0], radii[pj0], pi0, pj0, func)
    v = np.zeros_like(x)
    f = np.zeros_like(x)
    state = np.array([dt_max / 10.0, _FIRE["alpha0"], 0.0, 0.0])
    params = np.array(
        [dt_max, dt_max * 1e-3, _FIRE["n_delay"], _FIRE["f_inc"], _FIRE["f_dec"], _FIRE["alpha0"], _FIRE["f_alpha"],
         max_move]
    )
    counts = {"rebuilds": 0, "fire_s": 0.0, "newton_s": 0.0, "corrected": 0, "newton": 0}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(desc="minimize", unit="step")

    def report(stage, fnow, energy, newton_steps=0):
        if bar is not None:
            bar.update(int(state[3]) + counts["newton"] + newton_steps - bar.n)
            bar.set_postfix_str(f"{stage}: max|F| {fnow:.2e} (target {fmax:.0e}), E {energy:.10g}", refresh=False)

    def newton_log(d):
        report("Newton", d["max_force"], d["energy"], d["iteration"])

    def fire(target):
        """FIRE from the current x to max|F| <= target; returns (status, energy, fnow) with status 1 converged."""
        t_fire = time.perf_counter()
        try:
            return fire_loop(target)
        finally:
            counts["fire_s"] += time.perf_counter() - t_fire

    def fire_loop(target):
        while True:
            if fixed_pairs is None:
                pi, pj = build_pairs(x)
                counts["rebuilds"] += 1
            else:
                pi, pj = fixed_pairs
            x_ref = x.copy()
            budget = int(max_steps - state[3])
            if method == "numba":
                if threads > 1:
                    layout = parallel_layout(pi, pj, len(x))
                    pi, pj = layout[0], layout[1]
                else:
                    layout = (None, None) + _SERIAL
                status, energy, fnow = fire_chunk(
                    x, v, f, state, pi, pj, radii, matrix, inverse, periodic, terms_arr, x_ref, half_skin2,
                    target * target, budget, params, *layout[2:],
                )
            else:
                status, energy, fnow = _fire_chunk_numpy(
                    x, v, f, state, pi, pj, radii, box, total, x_ref, half_skin2, target, budget, params
                )
            report("FIRE", float(fnow), float(energy))
            if status != 2:
                return int(status), float(energy), float(fnow)

    def unjam():
        """Capped steepest descent while forces are too large for FIRE (deep overlaps in a stiff potential).

        FIRE's velocity norms overflow float64 once forces pass ~1e100; far below that its first steps are
        already dominated by ``max_move``. Each step moves the particle with the largest force component by
        ``max_move`` along its force (the others proportionally), until max|F_ik| <= 1e6 f_scale."""
        f_big = 1e6 * kmax * (rng if rng else 0.1 * float(radii.min())) / 6.0
        while state[3] < max_steps:
            pi, pj = fixed_pairs if fixed_pairs is not None else build_pairs(x)
            with np.errstate(over="ignore", invalid="ignore"):
                fx, _ = force_energy(x, pi, pj)
            fm = float(np.abs(fx).max()) if fx.size else 0.0  # the largest component: |F|^2 may overflow
            if not np.isfinite(fm):
                raise InvalidInputError(
                    f"{func}: the forces overflow float64 at the start (deep overlaps in {total!r}). Separate the "
                    f"particles first (minimize under a softer potential, e.g. Morse(kappa=10)) or check the radii."
                )
            if fm <= f_big:
                return
            x[:] += (max_move / fm) * fx
            state[3] += 1
            counts["rebuilds"] += fixed_pairs is None

    def stages():
        n_newton = 0
        unjam()
        if polish is None:
            status, energy, fnow = fire(fmax)
            converged = status == 1
        else:
            f_scale = kmax * (rng if rng else 0.1 * float(radii.min())) / 6.0  # kappa U0_max for Morse
            coarse = max(fmax, polish_fmax if polish_fmax is not None else 1e-5 * f_scale)
            converged = False
            while True:
                status, energy, fnow = fire(coarse)
                if status != 1:  # FIRE step budget spent before the coarse level
                    break
                if fnow <= fmax:
                    converged = True
                    break
                t_newton = time.perf_counter()
                out = newton_polish(
                    x, radii=radii, box=box, potential=total, force_energy=force_energy,
                    build_pairs=fixed_pairs if fixed_pairs is not None else build_pairs,
                    skin=skin if fixed_pairs is None else np.inf, fmax=fmax, max_iter=_NEWTON_MAX_ITER,
                    max_move=max_move, log=newton_log if bar is not None else None,
                )
                counts["newton_s"] += time.perf_counter() - t_newton
                n_newton += out["n_iter"]
                counts["newton"] = n_newton
                counts["corrected"] += out["n_corrected"]
                counts["rebuilds"] += out["n_rebuilds"]
                energy, fnow = out["energy"], out["max_force"]
                if out["converged"]:
                    converged = True
                    break
                # Newton failed from this start (indefinite Hessian, soft modes far from quadratic): FIRE on to a
                # tighter coarse level and try again; at coarse == fmax this is FIRE alone.
                v[:] = 0.0
                state[0], state[1], state[2] = dt_max / 10.0, _FIRE["alpha0"], 0.0
                coarse = max(fmax, 0.1 * min(coarse, fnow))
        return status, energy, fnow, n_newton, converged

    try:
        with numba_threads(threads if method == "numba" and threads > 1 else None):
            status, energy, fnow, n_newton, converged = stages()
    finally:
        if bar is not None:
            bar.close()
    n_steps = int(state[3])
    n_rebuilds = counts["rebuilds"]
    if not converged and check:
        raise NotConvergedError(
            f"minimize did not converge in {n_steps} FIRE steps and {n_newton} Newton steps: max force {fnow:.3g} > "
            f"fmax={fmax:g}. Raise max_steps, loosen fmax, or pass check=False to get the last configuration."
        )
    if not np.all(np.isfinite(x)):
        raise NotConvergedError(
            f"minimize diverged: positions became non-finite after {int(state[3])} FIRE steps (max force {fnow:.3g}). "
            f"Pass a smaller dt= or max_move=, or pre-relax overlapping particles under a softer potential."
        )
    wrapped, shifts = box.wrap(x, return_images=True)
    images = None if frame.images is None else shifts
    out = frame.replace(positions=wrapped, images=images, velocities=None)
    evals = np.empty(0)
    n_neg = 0
    t_eig = time.perf_counter()
    if eigenvalues:
        from ..topology import ContactNetwork

        if network is None:
            ii, jj = _pairs(x, box, radii, rng)
            net = ContactNetwork.from_edges(ii, jj, n_particles=out.n_particles)
        else:
            net = network
        if net.n_bonds:
            evals, scale, H = lowest_eigenvalues(out, potential=total, network=net, k=eigenvalues, return_hessian=True)
            if H.shape[0] <= _DENSE_EIG:
                n_neg = int((evals < -eig_tol * scale).sum())
            else:  # exact count by inertia: the k lowest can all be floppy zeros hiding a negative one
                n_neg = count_below(H, -eig_tol * scale)
    return MinimizeResult(
        frame=out,
        converged=converged,
        max_force=float(fnow),
        energy=float(energy),
        n_steps=n_steps,
        n_rebuilds=n_rebuilds,
        eigenvalues=evals,
        n_negative=n_neg,
        seconds=time.perf_counter() - t0,
        n_newton=n_newton,
        n_corrected=counts["corrected"],
        fire_seconds=counts["fire_s"],
        newton_seconds=counts["newton_s"],
        eig_seconds=time.perf_counter() - t_eig,
    )


def count_below(H, threshold):
    """Number of eigenvalues of the symmetric sparse ``H`` below ``threshold`` (< 0), by inertia.

    Sylvester's law of inertia: the negative pivots of a symmetric factorisation
    ``P^T (H - threshold I) P = L D L^T`` count the eigenvalues below ``threshold``. SuperLU in
    symmetric mode (row permutation = column permutation, diagonal pivots, AMD on H + H^T) gives
    ``D`` as the diagonal of U. One factorisation, no iteration, so floppy zero modes cannot hide a
    negative eigenvalue as they can in a shift-invert Lanczos run. An exactly zero pivot moves the
    threshold by 1e-3 of itself and retries.
    """
    import scipy.sparse as sp

    m = H.shape[0]
    eye = sp.eye_array(m, format="csc")
    for _ in range(5):
        try:
            fac = factorize(H - threshold * eye, general=False)
        except RuntimeError:  # exactly singular at this threshold
            threshold *= 1.001
            continue
        if fac.n_negative is not None:  # a symmetric factorisation with non-zero, finite pivots
            return fac.n_negative
        threshold *= 1.001
    # repeated breakdown: the dense count
    return int((np.linalg.eigvalsh(H.toarray()) < threshold).sum())


_DENSE_EIG = 600


def lowest_eigenvalues(frame, *, potential, network, k=6, return_hessian=False):
    """The ``k`` lowest eigenvalues of the Hessian of the bond energy and the scale mean|diag H|.

    Shift-invert Lanczos (scipy eigsh) about ``-1e-6 mean|diag H|``; dense eigvalsh below 600 dofs.
    ARPACK is capped at 100 restarts (ncv = max(2k + 1, 40)); if it has not converged all ``k`` by then
    the converged ones are returned (fewer than ``k``).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from ._elastic import hessian

    H = hessian(frame, potential=potential, network=network)
    m = H.shape[0]
    scale = float(np.abs(H.diagonal()).mean()) or 1.0
    k = min(k, m)
    if m <= _DENSE_EIG or k >= m - 1:
        lam = np.linalg.eigvalsh(H.toarray())[:k]
        return (lam, scale, H) if return_hessian else (lam, scale)
    sigma = -1e-6 * scale
    K = (H - sigma * sp.eye_array(m, format="csr")).tocsc()
    lu = factorize(K)
    if lu.n_negative:  # eigenvalues below the shift: diagonal pivots are not safe for an indefinite K
        lu.use_general()
    op = spla.LinearOperator((m, m), matvec=lu.solve, dtype=np.float64)
    try:
        # capped restarts: with many (near-)degenerate floppy modes next to the shift, ARPACK's default
        # (10 m restarts) can run for many minutes; the converged part is what it returns then
        mu = spla.eigsh(op, k=k, which="LM", return_eigenvectors=False, tol=1e-8, ncv=min(m - 1, max(2 * k + 1, 40)),
                        maxiter=_EIG_MAXITER)
    except spla.ArpackNoConvergence as exc:
        mu = np.asarray(exc.eigenvalues)
    lam = np.sort(sigma + 1.0 / mu)
    return (lam, scale, H) if return_hessian else (lam, scale)


def _forces_numpy(x, i, j, radii, box, potential):
    """Forces (N, 3) and energy of sum over pairs of U from ``potential.derivatives`` (any potential)."""
    vec = box.minimum_image(x[j] - x[i])
    r = np.sqrt(np.einsum("bk,bk->b", vec, vec))
    h = r - radii[i] - radii[j]
    U, dU, _ = potential.derivatives(h, radii[i], radii[j])
    g = (dU / r)[:, None] * vec
    out = np.zeros_like(x)
    np.add.at(out, i, g)
    np.add.at(out, j, -g)
    return out, float(np.sum(U))


def _fire_chunk_numpy(x, v, f, state, i, j, radii, box, potential, x_ref, half_skin2, fmax, max_steps, params):
    """Reference FIRE loop (same algorithm as the numba ``fire_chunk``), forces from potential.derivatives."""
    dt_max, dt_min, n_delay, f_inc, f_dec, alpha0, f_alpha, max_move = params
    dt, alpha, n_pos = state[0], state[1], state[2]

    def forces(xx):
        return _forces_numpy(xx, i, j, radii, box, potential)

    ff, energy = forces(x)
    f[:] = ff
    steps, status = 0, 0
    while True:
        fnow = float(np.sqrt((f * f).sum(axis=1).max()))
        if fnow <= fmax:
            status = 1
            break
        if steps >= max_steps:
            break
        P = float((f * v).sum())
        if P > 0:
            n_pos += 1
            if n_pos > n_delay:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            n_pos = 0
            dt = max(dt * f_dec, dt_min)
            alpha = alpha0
            x -= 0.5 * dt * v
            v[:] = 0.0
        v += dt * f
        vn, fn = np.sqrt((v * v).sum()), np.sqrt((f * f).sum())
        mix = alpha * vn / fn if fn > 0 else 0.0
        v *= 1.0 - alpha
        v += mix * f
        vmax = float(np.sqrt((v * v).sum(axis=1).max()))
        x += (dt if vmax * dt <= max_move else max_move / vmax) * v
        steps += 1
        ff, energy = forces(x)
        f[:] = ff
        if ((x - x_ref) ** 2).sum(axis=1).max() > half_skin2:
            status = 2
            break
    state[0], state[1], state[2] = dt, alpha, n_pos
    state[3] += steps
    return status, energy, fnow
