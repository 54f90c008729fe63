"""Energy minimisation of a frame under a pair potential: the FIRE -> Newton driver and the Hessian eigenvalue report."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validation import check_choice, check_float, check_int
from ..errors import NotConvergedError
from ..lib import numba_threads
from ..lib.neighbours import gap_pairs
from ..topology import ContactNetwork
from ._elastic import hessian
from ._fire import FireMinimizer
from ._newton import newton_polish
from ._potentials import PairPotential
from ._sparse import factorize

__all__ = ["minimize", "MinimizeResult", "lowest_eigenvalues", "count_below"]

#: Newton steps of one polish attempt.
_NEWTON_MAX_ITER = 500
_EIG_MAXITER = 100  # ARPACK restarts in lowest_eigenvalues
#: Up to this many degrees of freedom the eigenvalue report uses the dense spectrum.
_DENSE_EIG = 600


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

    See Also
    --------
    FireMinimizer : the FIRE stage as an object, to step or run by hand.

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
    check_choice(polish, "polish", func, ("newton", None))
    polish_fmax = check_float(polish_fmax, "polish_fmax", func, low=0.0, low_inclusive=False, allow_none=True)
    eigenvalues = check_int(eigenvalues, "eigenvalues", func, low=0)
    eig_tol = check_float(eig_tol, "eig_tol", func, low=0.0)
    fire = FireMinimizer._for(
        func, frame, potential=potential, repulsion=repulsion, network=network, fmax=fmax, max_steps=max_steps, dt=dt,
        skin=skin, max_move=max_move, method=method, threads=threads,
    )
    bar = _Progress(fire) if progress else None
    try:
        with numba_threads(fire.threads if fire.method == "numba" and fire.threads > 1 else None):
            converged, newton = _fire_newton(fire, polish, polish_fmax, bar)
    finally:
        if bar is not None:
            bar.close()
    fnow = fire.max_force
    if not converged and check:
        raise NotConvergedError(
            f"minimize did not converge in {fire.n_steps} FIRE steps and {newton['n_iter']} Newton steps: max force "
            f"{fnow:.3g} > fmax={fire.fmax:g}. Raise max_steps, loosen fmax, or pass check=False to get the last "
            "configuration."
        )
    if not np.all(np.isfinite(fire.x)):
        raise NotConvergedError(
            f"minimize diverged: positions became non-finite after {fire.n_steps} FIRE steps (max force {fnow:.3g}). "
            f"Pass a smaller dt= or max_move=, or pre-relax overlapping particles under a softer potential."
        )
    out = fire.to_frame()
    t_eig = time.perf_counter()
    evals, n_neg = _eigen_report(fire, out, eigenvalues, eig_tol)
    return MinimizeResult(
        frame=out,
        converged=converged,
        max_force=float(fnow),
        energy=float(fire.energy),
        n_steps=fire.n_steps,
        n_rebuilds=fire.n_rebuilds,
        eigenvalues=evals,
        n_negative=n_neg,
        seconds=time.perf_counter() - t0,
        n_newton=newton["n_iter"],
        n_corrected=newton["n_corrected"],
        fire_seconds=fire.fire_seconds,
        newton_seconds=newton["seconds"],
        eig_seconds=time.perf_counter() - t_eig,
    )


def _fire_newton(fire, polish, polish_fmax, bar):
    """FIRE to a coarse force level, Newton polish, FIRE on to a tighter level when Newton fails; FIRE alone
    with ``polish=None``. Moves ``fire``'s positions; returns (converged, Newton counters)."""
    newton = {"n_iter": 0, "n_corrected": 0, "seconds": 0.0}
    fmax = fire.fmax
    fire.unjam()
    if polish is None:
        return fire.run(), newton
    coarse = max(fmax, polish_fmax if polish_fmax is not None else 1e-5 * fire.f_scale)
    while True:
        if not fire.run(fmax=coarse):  # FIRE step budget spent before the coarse level
            return False, newton
        if fire.max_force <= fmax:
            return True, newton
        t_newton = time.perf_counter()
        out = newton_polish(
            fire.x, radii=fire.radii, box=fire.box, potential=fire.potential, force_energy=fire.force_energy,
            build_pairs=fire.pairs if fire.pairs is not None else fire.build_pairs,
            skin=fire.skin if fire.pairs is None else np.inf, fmax=fmax, max_iter=_NEWTON_MAX_ITER,
            max_move=fire.max_move, log=bar.newton if bar is not None else None,
        )
        newton["seconds"] += time.perf_counter() - t_newton
        newton["n_iter"] += out["n_iter"]
        newton["n_corrected"] += out["n_corrected"]
        fire.n_rebuilds += out["n_rebuilds"]
        fire.energy, fire.max_force = out["energy"], out["max_force"]
        if bar is not None:
            bar.newton_done = newton["n_iter"]
        if out["converged"]:
            return True, newton
        # Newton failed from this start (indefinite Hessian, soft modes far from quadratic): FIRE on to a
        # tighter coarse level and try again; at coarse == fmax this is FIRE alone.
        fire.restart()
        coarse = max(fmax, 0.1 * min(coarse, fire.max_force))


class _Progress:
    """A tqdm bar over FIRE and Newton steps with the stage, the largest force and the energy."""

    def __init__(self, fire):
        from tqdm.auto import tqdm  # optional dependency of the progress bar only

        self.fire, self.newton_done = fire, 0
        self.bar = tqdm(desc="minimize", unit="step")
        fire.on_chunk = lambda m: self.report("FIRE", m.max_force, m.energy)

    def report(self, stage, fnow, energy, newton_steps=0):
        bar = self.bar
        bar.update(self.fire.n_steps + self.newton_done + newton_steps - bar.n)
        bar.set_postfix_str(f"{stage}: max|F| {fnow:.2e} (target {self.fire.fmax:.0e}), E {energy:.10g}", refresh=False)

    def newton(self, d):
        self.report("Newton", d["max_force"], d["energy"], d["iteration"])

    def close(self):
        self.fire.on_chunk = None
        self.bar.close()


def _eigen_report(fire, out, eigenvalues, eig_tol):
    """The lowest Hessian eigenvalues at the result and the count of negative ones (see MinimizeResult)."""
    if not eigenvalues:
        return np.empty(0), 0
    if fire.network is None:
        ii, jj = gap_pairs(fire.x, fire.box, fire.radii, fire.pair_range)
        net = ContactNetwork.from_edges(ii, jj, n_particles=out.n_particles)
    else:
        net = fire.network
    if not net.n_bonds:
        return np.empty(0), 0
    evals, scale, H = lowest_eigenvalues(out, potential=fire.potential, network=net, k=eigenvalues,
                                         return_hessian=True)
    if H.shape[0] <= _DENSE_EIG:
        return evals, int((evals < -eig_tol * scale).sum())
    # exact count by inertia: the k lowest can all be floppy zeros hiding a negative one
    return evals, count_below(H, -eig_tol * scale)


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



def lowest_eigenvalues(frame, *, potential, network, k=6, return_hessian=False):
    """The ``k`` lowest eigenvalues of the Hessian of the bond energy and the scale mean|diag H|.

    Shift-invert Lanczos (scipy eigsh) about ``-1e-6 mean|diag H|``; dense eigvalsh below 600 dofs.
    ARPACK is capped at 100 restarts (ncv = max(2k + 1, 40)); if it has not converged all ``k`` by then
    the converged ones are returned (fewer than ``k``).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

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
