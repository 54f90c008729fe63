"""FIRE 2.0 minimiser state as an object: positions, velocities, time step, mixing, pair list, step counts.

:func:`gelnet.mechanics.minimize` is a short driver around it (FIRE to a coarse force level, Newton polish,
FIRE again on failure); :class:`FireMinimizer` is the stage that can also be stepped by hand.
"""

from __future__ import annotations

import time

import numpy as np

from .._validation import check_choice, check_float, check_int
from ..errors import InvalidInputError
from ..frame import require_particles
from ..io import as_frame
from ..lib.neighbours import gap_pairs
from ._fire_kernels import fire_chunk, forces, parallel_layout
from ._potentials import PairPotential, SumPotential, check_potential, finite_derivatives

__all__ = ["FireMinimizer"]

#: FIRE 2.0 constants (Guenole et al. 2020): delay before dt grows, dt growth and cut, initial mixing and its decay.
FIRE_CONSTANTS = dict(n_delay=5, f_inc=1.1, f_dec=0.5, alpha0=0.25, f_alpha=0.99)
# empty layout: fire_chunk runs the serial force kernel
_SERIAL = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)), np.empty(0))


def _stiffness(terms, amax):
    """Largest pair stiffness of the built-in potential terms (2 kappa^2 U0 for Morse, k for springs)."""
    k = 0.0
    for code, p0, p1, p2, _p3, _r in terms:
        if code == 0:
            u0 = p0 * amax if p2 else p0
            k = max(k, 2 * p1 * p1 * u0)
        else:
            k = max(k, p0)
    return k


class FireMinimizer:
    r"""FIRE 2.0 energy minimisation of a frame under a pair potential, one step or many at a time.

    Holds the minimiser's state: unwrapped positions ``x`` (N, 3), velocities ``v``, forces ``f``, the time
    step ``dt``, the mixing ``alpha``, the count of downhill steps ``n_pos``, the pair list and the counters
    ``n_steps`` and ``n_rebuilds``. Each call of :meth:`run` continues from that state: with a fixed
    ``network=``, ``m.run(10); m.run(10)`` moves the particles exactly as ``m.run(20)`` does; with free bonds each
    call starts on a fresh pair list, whose pair order changes the force sums at round-off.

    Parameters
    ----------
    frame : Frame
    potential : PairPotential, keyword-only
        Built-in potentials (Morse, HarmonicSpring, HarmonicRepulsion and their sums) run in the numba
        kernel; any other works with ``method="numpy"``.
    repulsion : PairPotential, optional
        Added to ``potential``.
    network : ContactNetwork, optional
        Fixed bonds (no rebuilds); the potential's cutoff still applies. Without it pairs interact when their
        gap is within the potential's ``range``, from a pair list rebuilt with a skin whenever a particle has
        moved more than half of it.
    fmax : float, default 1e-8
        The force level of :attr:`converged` and the default target of :meth:`run`.
    max_steps : int, default 200000
        Step budget over the minimiser's life (all calls of :meth:`run` and :meth:`unjam` together).
    dt, skin, max_move, method, threads
        As in :func:`minimize`. ``threads`` > 1 selects the thread-parallel force kernel; the caller sets numba's
        thread count (:func:`gelnet.lib.numba_threads`), as :func:`minimize` does.

    Attributes
    ----------
    x, v, f : (N, 3) float64
        Positions (unwrapped), velocities and forces (forces of the last evaluation).
    energy, max_force : float
        Energy and largest force norm at the end of the last :meth:`run` (``nan`` / ``inf`` before).
    n_steps, n_rebuilds : int
        FIRE steps (:meth:`unjam`'s included) and pair-list builds so far.
    dt, alpha, n_pos : float, float, int
        FIRE's time step, velocity mixing and downhill-step count.
    fire_seconds : float
        Wall time spent in :meth:`run`.
    pairs : tuple of (M,) int64 arrays or None
        The fixed pair list (``network=``), None with free bonds.
    dt_max, skin, max_move, pair_range, k_max : float
        Resolved settings and the largest pair stiffness.

    Notes
    -----
    FIRE 2.0 (Guenole et al., Comput. Mater. Sci. 175, 109584 (2020)): semi-implicit Euler, velocity mixing
    ``v <- (1 - alpha) v + alpha |v| F/|F|``, dt grows by 1.1 after 5 downhill steps up to ``dt_max``, halves
    (and v = 0, x backs off half a step) uphill; no particle moves more than ``max_move`` in a step. The steps
    run in the numba kernel ``fire_chunk`` (or its numpy reference) on a fixed pair list until convergence,
    the step budget or a move past half the skin, which triggers a rebuild. Cost per step O(n_pairs).

    Examples
    --------
    >>> import gelnet
    >>> from gelnet.mechanics import FireMinimizer, Morse
    >>> f = gelnet.Frame([[0, 0, 0], [2.02, 0, 0]], 1.0, gelnet.Box.cube(10))
    >>> m = FireMinimizer(f, potential=Morse(D0=1.0, kappa=60.0), fmax=1e-8)
    >>> m.run()
    True
    >>> m.converged, round(float(m.x[1, 0] - m.x[0, 0]), 8)
    (True, 2.0)
    """

    def __init__(
        self,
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
        threads: int = 1,
    ):
        self._setup(
            "FireMinimizer", frame, potential=potential, repulsion=repulsion, network=network, fmax=fmax,
            max_steps=max_steps, dt=dt, skin=skin, max_move=max_move, method=method, threads=threads,
        )

    @classmethod
    def _for(cls, func, frame, **options):
        """A minimiser whose validation messages name ``func`` (the public function that builds it)."""
        self = cls.__new__(cls)
        self._setup(func, frame, **options)
        return self

    # ------------------------------------------------------------------ set-up
    def _setup(self, func, frame, *, potential, repulsion, network, fmax, max_steps, dt, skin, max_move, method,
               threads):
        """Validate the options (messages name ``func``), resolve the defaults, check the start, zero the state."""
        frame = as_frame(frame, func)
        require_particles(frame, func)
        total = self._total_potential(potential, repulsion, func)
        self.frame, self.potential, self.network, self.func = frame, total, network, func
        self.fmax = check_float(fmax, "fmax", func, low=0.0, low_inclusive=False)
        self.max_steps = check_int(max_steps, "max_steps", func, low=0)
        self.method = check_choice(method, "method", func, ("numba", "numpy"))
        self.threads = check_int(threads, "threads", func, low=1)
        self.box = box = frame.box
        self.radii = radii = np.ascontiguousarray(frame.radii)
        terms = total._terms()
        self._check_bonds(terms, network)
        if terms is not None:
            self._terms = np.array(terms, dtype=np.float64).reshape(-1, 6)
            self.k_max = _stiffness(terms, float(radii.max()))
        else:
            self._terms = None
            h_probe = np.array([0.0])
            self.k_max = float(abs(total.derivatives(h_probe, radii.max(), radii.max())[2][0])) or 1.0
        dt_max = check_float(dt, "dt", func, low=0.0, low_inclusive=False, allow_none=True)
        self.dt_max = 0.25 / np.sqrt(self.k_max) if dt_max is None else dt_max
        if skin is None:
            skin = max(2.0 * (self.pair_range or 0.0), 0.01 * float(radii.min()))
        self.skin = skin = check_float(skin, "skin", func, low=0.0, low_inclusive=False)
        self.max_move = self._default_max_move(max_move, skin, network, terms, radii, func)
        self._matrix, self._inverse = np.ascontiguousarray(box.matrix), np.ascontiguousarray(box.inverse)
        self._periodic = np.asarray(box.periodic, dtype=np.bool_)
        if network is not None:
            self.pairs = (
                np.ascontiguousarray(network.i, dtype=np.int64), np.ascontiguousarray(network.j, dtype=np.int64)
            )
            self._half_skin2 = np.inf
        else:
            self.pairs = None
            self._half_skin2 = (0.5 * skin) ** 2
        self.x = np.array(frame.unwrapped_positions if frame.images is not None else frame.positions,
                          dtype=np.float64)
        self._check_start()
        self.v = np.zeros_like(self.x)
        self.f = np.zeros_like(self.x)
        c = FIRE_CONSTANTS
        # state: [dt, alpha, n_pos, steps_done], updated in place by the kernel
        self._state = np.array([self.dt_max / 10.0, c["alpha0"], 0.0, 0.0])
        self._params = np.array([self.dt_max, self.dt_max * 1e-3, c["n_delay"], c["f_inc"], c["f_dec"], c["alpha0"],
                                 c["f_alpha"], self.max_move])
        self.n_rebuilds = 0
        self.fire_seconds = 0.0
        self.energy = np.nan
        self.max_force = np.inf
        #: called with the minimiser after each run of steps on one pair list (progress bars)
        self.on_chunk = None

    @staticmethod
    def _total_potential(potential, repulsion, func):
        check_potential(potential, func)
        if repulsion is None:
            return potential
        check_potential(repulsion, func)
        return SumPotential(potential, repulsion)

    def _check_bonds(self, terms, network):
        """The potential suits the method, free bonds have a finite range, a fixed network fits the frame."""
        total = self.potential
        if self.method == "numba" and terms is None:
            raise InvalidInputError(
                f"{self.func}(method='numba') supports the built-in potentials only; got {total!r}. Use method='numpy'."
            )
        self.pair_range = total.range
        if network is None and self.pair_range is None:
            raise InvalidInputError(
                f"{self.func} with free bonds needs a potential with a finite range (e.g. Morse, or "
                "HarmonicSpring(cutoff=...)); or pass network= to fix the bonds."
            )
        if network is not None and network.n_particles != self.frame.n_particles:
            raise InvalidInputError(
                f"The 'network' parameter of {self.func} has {network.n_particles} particles but the frame has "
                f"{self.frame.n_particles}."
            )

    @staticmethod
    def _default_max_move(max_move, skin, network, terms, radii, func):
        max_move = check_float(max_move, "max_move", func, low=0.0, low_inclusive=False, allow_none=True)
        if max_move is None:
            max_move = 0.25 * skin if network is None else 0.1 * float(radii.min())
            if network is not None and terms is not None:
                kappas = [t[2] for t in terms if t[0] == 0]
                if kappas:  # a Morse well is ~1/kappa wide: larger jumps blow stiff, overlapping starts apart
                    max_move = min(max_move, 1.5 / max(kappas))
        return max_move

    def _check_start(self):
        """A deep overlap in a stiff potential overflows float64 (Morse: exp(2 kappa |h|)); refuse it before FIRE
        turns it into NaN positions."""
        x, box, radii = self.x, self.box, self.radii
        pi0, pj0 = self.pairs if self.pairs is not None else gap_pairs(x, box, radii, self.pair_range)
        if len(pi0):
            vec0 = box.minimum_image(x[pj0] - x[pi0])
            r0 = np.sqrt(np.einsum("bk,bk->b", vec0, vec0))
            same = np.flatnonzero(r0 <= 1e-12 * float(radii.max()))
            if same.size:
                a, b = int(pi0[same[0]]), int(pj0[same[0]])
                raise InvalidInputError(
                    f"{self.func}: particles {a} and {b}" + (f" (and {same.size - 1} more pairs)" if same.size > 1 else "")
                    + " sit at the same position, so "
                    f"the force between them has no direction. Remove the duplicated particles (e.g. a tracking "
                    f"artefact: gelnet.topology.contact_network warns about overlaps) before minimising."
                )
            h0 = r0 - radii[pi0] - radii[pj0]
            finite_derivatives(self.potential, h0, radii[pi0], radii[pj0], pi0, pj0, self.func)

    # ------------------------------------------------------------------ state
    @property
    def dt(self) -> float:
        return float(self._state[0])

    @property
    def alpha(self) -> float:
        return float(self._state[1])

    @property
    def n_pos(self) -> int:
        return int(self._state[2])

    @property
    def n_steps(self) -> int:
        return int(self._state[3])

    @property
    def converged(self) -> bool:
        """max_i |F_i| <= fmax at the end of the last :meth:`run`."""
        return bool(self.max_force <= self.fmax)

    @property
    def f_scale(self) -> float:
        """The potential's force scale k_max range / 6 (``kappa U0_max`` for Morse)."""
        return self.k_max * (self.pair_range if self.pair_range else 0.1 * float(self.radii.min())) / 6.0

    def restart(self) -> None:
        """Zero the velocities and reset dt, alpha and the downhill count (after the positions were moved)."""
        self.v[:] = 0.0
        self._state[0], self._state[1], self._state[2] = self.dt_max / 10.0, FIRE_CONSTANTS["alpha0"], 0.0

    def build_pairs(self, x):
        """Candidate pairs within range + skin of positions ``x`` (the free-bond pair list)."""
        return gap_pairs(x, self.box, self.radii, self.pair_range + self.skin)

    def force_energy(self, x, i, j):
        """Forces (N, 3) and energy at positions ``x`` over the pairs (i, j)."""
        if self.method == "numba":
            out = np.empty_like(x)
            e = forces(x, i, j, self.radii, self._matrix, self._inverse, self._periodic, self._terms, out)
            return out, float(e)
        return _forces_numpy(x, i, j, self.radii, self.box, self.potential)

    # ------------------------------------------------------------------ stepping
    def step(self) -> bool:
        """One FIRE step (none when already converged); returns :attr:`converged`."""
        return self.run(1)

    def run(self, n: int | None = None, *, fmax: float | None = None) -> bool:
        """FIRE steps until max|F| <= ``fmax`` (default the minimiser's), ``n`` more steps, or the step budget.

        Returns True when the force level was reached. Pair lists are rebuilt as particles move.
        """
        target = self.fmax if fmax is None else fmax
        stop = self.max_steps if n is None else min(self.max_steps, self.n_steps + int(n))
        t_fire = time.perf_counter()
        try:
            while True:
                status = self._chunk(target, stop)
                if status != 2:
                    return status == 1
        finally:
            self.fire_seconds += time.perf_counter() - t_fire

    def _chunk(self, target, stop):
        """FIRE steps on one pair list; status 0 budget, 1 converged, 2 rebuild needed."""
        x, state = self.x, self._state
        if self.pairs is None:
            pi, pj = self.build_pairs(x)
            self.n_rebuilds += 1
        else:
            pi, pj = self.pairs
        x_ref = x.copy()
        budget = int(stop - state[3])
        if self.method == "numba":
            if self.threads > 1:
                layout = parallel_layout(pi, pj, len(x))
                pi, pj = layout[0], layout[1]
            else:
                layout = (None, None) + _SERIAL
            status, energy, fnow = fire_chunk(
                x, self.v, self.f, state, pi, pj, self.radii, self._matrix, self._inverse, self._periodic,
                self._terms, x_ref, self._half_skin2, target * target, budget, self._params, *layout[2:],
            )
        else:
            status, energy, fnow = _fire_chunk_numpy(
                x, self.v, self.f, state, pi, pj, self.radii, self.box, self.potential, x_ref, self._half_skin2,
                target, budget, self._params,
            )
        self.energy, self.max_force = float(energy), float(fnow)
        if self.on_chunk is not None:
            self.on_chunk(self)
        return int(status)

    def unjam(self) -> None:
        """Capped steepest descent while forces are too large for FIRE (deep overlaps in a stiff potential).

        FIRE's velocity norms overflow float64 once forces pass ~1e100; far below that its first steps are
        already dominated by ``max_move``. Each step moves the particle with the largest force component by
        ``max_move`` along its force (the others proportionally), until max|F_ik| <= 1e6 f_scale. Steps count
        towards ``n_steps``.
        """
        x, state = self.x, self._state
        rng = self.pair_range
        f_big = 1e6 * self.k_max * (rng if rng else 0.1 * float(self.radii.min())) / 6.0
        while state[3] < self.max_steps:
            pi, pj = self.pairs if self.pairs is not None else self.build_pairs(x)
            with np.errstate(over="ignore", invalid="ignore"):
                fx, _ = self.force_energy(x, pi, pj)
            fm = float(np.abs(fx).max()) if fx.size else 0.0  # the largest component: |F|^2 may overflow
            if not np.isfinite(fm):
                raise InvalidInputError(
                    f"{self.func}: the forces overflow float64 at the start (deep overlaps in {self.potential!r}). "
                    f"Separate the particles first (minimize under a softer potential, e.g. Morse(kappa=10)) or "
                    f"check the radii."
                )
            if fm <= f_big:
                return
            x[:] += (self.max_move / fm) * fx
            state[3] += 1
            self.n_rebuilds += self.pairs is None

    def to_frame(self):
        """The current configuration as a Frame (positions wrapped; images updated when the input had images)."""
        wrapped, shifts = self.box.wrap(self.x, return_images=True)
        images = None if self.frame.images is None else shifts
        return self.frame.replace(positions=wrapped, images=images, velocities=None)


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
