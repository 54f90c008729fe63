"""The embedded engine: gelnet's numba CM-DPD integrator (stage set-up, stepping, checkpoints, resume).

The scene's law comes from :func:`gelnet.sim.protocol.pair_table`, the kernels from :mod:`gelnet.sim._kernels`
(numpy twins in :mod:`gelnet.sim._reference`); the stage loop, output frames and run directory are shared with the
other engines (:mod:`.base`, :mod:`gelnet.sim.rundir`).
"""

from __future__ import annotations

import os
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ... import _validation as V
from ...errors import GelnetWarning, InvalidInputError
from ...lib import numba_threads
from .._kernels_meta import P_CRANGE, P_KT, T_FC, T_RCUT
from ..protocol import Stage, build_system, contact_stability, pair_table
from ..rundir import SCENE_FILE, SimulationError, open_gsd, truncate_gsd, write_status
from ..scene import Scene
from .base import Engine, RunState, _Killed, begin

__all__ = ["EmbeddedEngine", "EmbeddedRun", "pair_forces_on", "stage_skin", "CHECKPOINT", "PARALLEL_MIN_PARTICLES",
           "ADAPTIVE_THREADS"]

CHECKPOINT = "checkpoint.npz"
SKIN = 0.4
SKIN_EXPLICIT = 0.25
_CHECKPOINT_VERSION = 1


def pair_forces_on(scene: Scene, stage: Stage, pos: np.ndarray, typ: np.ndarray, box, *,
                   vel: np.ndarray | None = None, terms: str = "all") -> tuple[np.ndarray, np.ndarray]:
    r"""Deterministic pair forces of the embedded engine for ``scene``'s force law in ``stage`` on one configuration.

    The reference the other engines are checked against (docs/sim.md): the same numba kernels as
    the engine (pair list, CM-DPD pair law), with the random pair noise switched off (its amplitude uses
    kT = 0; the DPD repulsion keeps A = 25 kT of the stage) and no one-body Langevin terms.

    Parameters
    ----------
    scene : Scene
    stage : Stage
        One of :func:`stages` (D0, kappa, kT, shear rate).
    pos : (N, 3) float array
        Positions in ``box`` (periodic; any image: minimum images are taken).
    typ : (N,) int array
        Type ids in the engine's order: 0 = S, 1 = L, 2 = W (solvent bead), as :func:`build_system`.
    box : gelnet.Box
        Periodic box, at most an xy tilt (Lees-Edwards); xz = yz = 0.
    vel : (N, 3) float array or None
        Velocities (None: zero) for the dissipative terms; under shear (``stage.rate``) the image of j across a
        y face moves with v_j + n_y rate L_y x (Lees-Edwards with velocity remap).
    terms : {"all", "contact"}
        Every pair term of the law (default), or the stiff contact repulsion alone: what the authors' HOOMD-blue
        build leaves out of its virial, added back to the stress of a HOOMD run (:mod:`.hoomd`).

    Returns
    -------
    forces : (N, 3) float64
        Conservative + contact + dissipative (DPD, lubrication) pair forces on each particle.
    virial : (6,) float64
        sum over pairs of r_ij,a F_ij,b in HOOMD order xx, xy, xz, yy, yz, zz (not divided by V).

    Notes
    -----
    Cost O(N) (cell list, then one pass over the pairs). The result does not depend on numba's thread count.

    Examples
    --------
    >>> sc = gs.load_scene("demo")  # doctest: +SKIP
    >>> f, w = pair_forces_on(sc, stages(sc)[1], pos, typ, gelnet.Box.cube(sc.system.L))  # doctest: +SKIP
    """
    from .. import _kernels as K

    where = "gelnet.sim.engines.embedded.pair_forces_on"
    sysd = build_system(scene)
    a_type = np.asarray(sysd["a_type"], dtype=np.float64)
    pos = np.ascontiguousarray(V.check_array(pos, "pos", where, dtype=np.float64, shape=(None, 3)))
    n = len(pos)
    typ = np.ascontiguousarray(np.asarray(typ), dtype=np.int64)
    if typ.shape != (n,) or (n and (typ.min() < 0 or typ.max() >= len(a_type))):
        raise InvalidInputError(
            f"The 'typ' parameter of {where} must be {n} type ids in 0..{len(a_type) - 1} "
            f"({', '.join(sysd['types'])}). Got shape {typ.shape}"
            + (f", ids {typ.min()}..{typ.max()}" if typ.size else "") + " instead."
        )
    if vel is None:
        vel = np.zeros((n, 3))
    else:
        vel = np.ascontiguousarray(V.check_array(vel, "vel", where, dtype=np.float64, shape=(n, 3)))
    if getattr(box, "xz", 0.0) != 0.0 or getattr(box, "yz", 0.0) != 0.0 or not all(box.periodic):
        raise InvalidInputError(
            f"The 'box' parameter of {where} must be periodic with at most an xy tilt. Got {box!r} instead."
        )
    b = np.array([box.Lx, box.Ly, box.Lz, box.xy], dtype=np.float64)
    if terms not in ("all", "contact"):
        raise InvalidInputError(f"The 'terms' parameter of {where} must be 'all' or 'contact'. Got {terms!r} instead.")
    tab, prm = pair_table(scene, stage)
    if terms == "contact":
        # the contact term alone, listed out to its own range
        fc = tab[T_FC].copy()
        tab = np.zeros_like(tab)
        tab[T_FC] = fc
        tab[T_RCUT] = np.where(fc != 0.0, prm[P_CRANGE], 0.0)
    prm = prm.copy()
    prm[P_KT] = 0.0  # the noise amplitude only: A, gamma, mu are set from the stage's kT in the table
    radii = a_type[typ]
    skin = 0.1
    with _engine_threads(n):
        pi, pj = K.build_pairs(pos, typ, radii, b, tab, skin)
        force = np.zeros((n, 3))
        virial = np.zeros(6)
        K.pair_forces(pos, vel, typ, radii, pi, pj, b, tab, prm, 0, 0, force, virial, float(stage.rate * prm[K.P_LE]))
    return force, virial


class EmbeddedRun(RunState):
    """One run of the embedded engine: the shared :class:`~.base.RunState` plus pair list, kernels, checkpoints."""

    def __init__(self, scene: Scene, out: Path, *, progress: bool):
        super().__init__(scene, out, progress=progress)
        self.pi = self.pj = None
        self.tab = self.prm = None
        self.zeta = None
        # beads move ~10x faster than colloids and dominate the pair count, which grows as (r_c + skin)^3:
        # a thinner skin for the explicit solvent (measured optimum 0.2-0.3 at rho = 3, L = 15)
        self.base_skin = SKIN_EXPLICIT if scene.fidelity == "explicit" else SKIN
        self.tuner = _ThreadTuner()
        self.skin = self.base_skin

    # -------------------------------------------------------------- kernels
    def _k(self):
        from .. import _kernels

        return _kernels

    def stage_zeta(self):
        """Langevin frictions of the current stage.

        Implicit: Stokes 6 pi eta0 a on every colloid, always. Explicit: none (the DPD thermostat), except
        during "equilibrate", where every particle gets a friction of 10 m per time unit so that the heat of
        the initial structure relaxing is removed in ~0.1 time units instead of ~1.
        """
        s = self.sysd
        if self.scene.fidelity == "implicit":
            return s["zeta"]
        if self.stages[self.stage_index].name == "equilibrate":
            return 10.0 * s["mass"]
        return np.zeros(self.n)

    def enter_stage(self):
        """Switch parameters to the current stage: new table, new pair list, fresh forces."""
        st = self.stages[self.stage_index]
        K = self._k()
        self.tab, self.prm = pair_table(self.scene, st)
        self.zeta = self.stage_zeta()
        self.skin = stage_skin(st, self.dt, self.box[1], base=self.base_skin)
        old_rate = self.state[1]
        if st.rate != old_rate:
            # the implicit solvent is taken to be in steady shear from the start: add the affine profile
            self.vel[:, 0] += (st.rate - old_rate) * self.pos[:, 1]
        self.state[1] = st.rate
        with _engine_threads(self.n):
            self.pi, self.pj = K.build_pairs(self.pos, self.sysd["typ"], self.sysd["radii"], self.box, self.tab,
                                             self.skin)
            self.disp[:] = 0.0
            self.state[2] = self.state[0]
            self.state[4] = K.compute_forces(self.pos, self.vel, self.sysd["typ"], self.sysd["radii"], self.zeta,
                                             self.pi, self.pj, self.box, self.tab, self.prm,
                                             st.rate * self.prm[K.P_LE], self.seed,
                                             self.step, self.force, self.virial)

    def _steps(self, nsteps):
        K = self._k()
        s = self.sysd
        self.pi, self.pj = K.run_steps(self.pos, self.vel, self.force, self.image, s["typ"], s["radii"],
                                       s["mass"], self.zeta, self.pi, self.pj, self.disp, self.box, self.tab,
                                       self.prm, self.state, self.seed, self.step, nsteps, self.skin, self.virial)
        self.step += nsteps

    def advance(self, nsteps):
        import numba

        kmax = numba.get_num_threads()
        if kmax == 1 or self.n < PARALLEL_MIN_PARTICLES or not ADAPTIVE_THREADS:
            with _engine_threads(self.n):
                self._steps(nsteps)
        else:
            # results do not depend on the thread count, so the engine may pick, slice by slice, whichever of
            # 1 and kmax threads runs faster on this machine now (on a loaded machine a thread that is
            # descheduled stalls every step; one thread then wins)
            tuner = self.tuner
            end = self.step + nsteps
            with numba_threads(kmax):  # restores kmax after the slices
                while self.step < end:
                    k = tuner.pick(kmax)
                    m = min(end - self.step, tuner.slice_steps(k))
                    numba.set_num_threads(k)
                    t0 = time.perf_counter()
                    self._steps(m)
                    tuner.record(k, (time.perf_counter() - t0) / m)
                    if not np.isfinite(self.state[4]):  # run_steps stopped on an unstable step
                        break
        if not np.all(np.isfinite(self.pos)) or not np.isfinite(self.state[4]):
            raise SimulationError(
                f"The integration became unstable at step {self.step} (non-finite positions or energy). "
                "Lower protocol.dt or check the interactions."
            )

    # -------------------------------------------------------------- output
    def pressure_tensor(self):
        m = self.sysd["mass"]
        u = self.vel.copy()
        u[:, 0] -= self.state[1] * self.pos[:, 1]
        k = np.einsum("i,ia,ib->ab", m, u, u)
        V = self.box[0] * self.box[1] * self.box[2]
        kin = np.array([k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2], k[2, 2]])
        ndof = max(3 * self.n - 3, 1)
        T = float(np.einsum("i,ia,ia->", m, u, u) / ndof)
        return (kin + self.virial) / V, T

    def checkpoint(self):
        self.gsd.flush()
        self.log.flush()
        path = self.out / CHECKPOINT
        tmp = self.out / (CHECKPOINT + ".tmp.npz")
        np.savez(
            tmp, version=_CHECKPOINT_VERSION, run_id=self.scene.run_id, pos=self.pos, vel=self.vel, force=self.force,
            image=self.image, disp=self.disp, pi=self.pi, pj=self.pj, box=self.box, state=self.state,
            virial=self.virial, step=self.step, stage_index=self.stage_index, n_frames=self.n_frames,
            n_logs=self.n_logs, last_frame_step=self.last_frame_step, last_log_step=self.last_log_step,
        )
        # temp + os.replace: a killed process leaves either the old or the new checkpoint, never half of one
        # (no fsync: it guards against power loss, not kills, and costs ~10 ms a call on network disks)
        os.replace(tmp, path)

    def restore(self):
        path = self.out / CHECKPOINT
        with np.load(path) as z:
            if str(z["run_id"]) != self.scene.run_id:
                raise SimulationError(
                    f"The checkpoint in {self.out} belongs to run {z['run_id']}, not {self.scene.run_id}."
                )
            self.pos, self.vel, self.force = z["pos"].copy(), z["vel"].copy(), z["force"].copy()
            self.image, self.disp = z["image"].copy(), z["disp"].copy()
            self.pi, self.pj = z["pi"].copy(), z["pj"].copy()
            self.box, self.state, self.virial = z["box"].copy(), z["state"].copy(), z["virial"].copy()
            self.step, self.stage_index = int(z["step"]), int(z["stage_index"])
            self.n_frames, self.n_logs = int(z["n_frames"]), int(z["n_logs"])
            self.last_frame_step, self.last_log_step = int(z["last_frame_step"]), int(z["last_log_step"])
        truncate_gsd(self.out / self.scene.output.gsd, self.n_frames)
        truncate_gsd(self.out / self.scene.output.log, self.n_logs)
        if self.stage_index < len(self.stages):
            self.tab, self.prm = pair_table(self.scene, self.stages[self.stage_index])
            self.zeta = self.stage_zeta()
            self.skin = stage_skin(self.stages[self.stage_index], self.dt, self.box[1], base=self.base_skin)


def stage_skin(stage: Stage, dt: float, Ly: float, *, base: float = SKIN) -> float:
    """Pair-list skin: ``base`` (0.4 a_S; 0.25 for the explicit solvent) at rest; under shear wide enough for ~20
    steps of image sliding (<= 1.5 a_S).

    Across the y faces images slide by rate * dt * Ly per step, which forces a rebuild every skin / (rate dt Ly)
    steps; a wider skin costs more pairs per force call but far fewer rebuilds.
    """
    if stage.rate == 0:
        return base
    return float(min(1.5, max(base, 20 * abs(stage.rate) * dt * Ly)))


#: below this many particles the engine runs on one thread whatever numba's thread count: a step of a small
#: system is too short to pay for waking threads three times. Above it the thread tuner measures 1 and k threads
#: while running and keeps the faster (on a loaded machine a descheduled thread stalls every step: one wins).
#: Results do not depend on the thread count either way. Was 5000 (session 3 measured two threads slower on the
#: 1990-colloid demo); re-measured 2026-12-17 on a quiet 2-core machine: the demo's first 82,000 steps in 12.8 s
#: and 13.7 s with the tuner against 19.2 s and 18.2 s on one thread (bench_sim: 10,600 vs 7,200 steps/s).
PARALLEL_MIN_PARTICLES = 1000


#: let the engine choose between 1 thread and numba's thread count by measuring (see :class:`_ThreadTuner`)
ADAPTIVE_THREADS = True


class _ThreadTuner:
    """Per-step wall times of 1 and k threads (running means); picks the faster, re-probes the other now and then.

    Slices last ~0.25 s; the first slice of each thread count is not recorded (it may include compilation).
    """

    PROBE_EVERY = 16
    SLICE_S = 0.25

    def __init__(self):
        self.est = {}
        self.seen = set()
        self.n = 0

    def pick(self, kmax):
        self.n += 1
        for k in (kmax, 1):
            if k not in self.est:
                return k
        best = min((kmax, 1), key=lambda k: self.est[k])
        if self.n % self.PROBE_EVERY == 0:
            return 1 if best == kmax else kmax
        return best

    def slice_steps(self, k):
        if not self.est:
            return 10
        t = self.est.get(k, max(self.est.values()))
        return int(max(5, min(5000, self.SLICE_S / t)))

    def record(self, k, t):
        if k not in self.seen:
            self.seen.add(k)
            return
        self.est[k] = t if k not in self.est else 0.5 * (self.est[k] + t)


@contextmanager
def _engine_threads(n: int):
    """numba's thread count for a system of ``n`` particles (see :data:`PARALLEL_MIN_PARTICLES`)."""
    with numba_threads(1 if n < PARALLEL_MIN_PARTICLES else None):
        yield


class EmbeddedEngine(Engine):
    """gelnet's own engine (numba; no optional package)."""

    name = "embedded"
    checkpoint = CHECKPOINT

    def prepare(self, scene: Scene, **options):
        if options:
            raise InvalidInputError(
                f"The 'engine_options' parameter of gelnet.sim.run is for the lammps and hoomd engines; the embedded "
                f"engine takes none. Got {sorted(options)} instead (its thread count is numba's: NUMBA_NUM_THREADS)."
            )
        stab = contact_stability(scene)
        if stab > 1.5:
            warnings.warn(
                f"protocol.dt = {scene.protocol.dt:g} puts the stiff contact repulsion at omega dt = {stab:.2f} "
                "(velocity Verlet is unstable above 2 and inaccurate well before): use dt <= "
                f"{scene.protocol.dt * 1.0 / stab:.2g} for omega dt <= 1.",
                GelnetWarning, stacklevel=4,
            )

    def execute(self, scene: Scene, out: Path, setup, *, resume: bool, progress: bool):
        r = EmbeddedRun(scene, out, progress=progress)
        resumed = begin(out, scene, resume, out / CHECKPOINT)
        if resumed:
            r.restore()
            entered = r.step > sum(s.n_steps for s in r.stages[: r.stage_index])
            r.gsd = open_gsd(out / scene.output.gsd, "a")
            r.log = open_gsd(out / scene.output.log, "a")
        else:
            scene.write(out / SCENE_FILE)
            r.place()
            r.gsd = open_gsd(out / scene.output.gsd, "w")
            r.log = open_gsd(out / scene.output.log, "w")
            r.enter_stage()
            r.write_frame()
            r.write_log()
            r.checkpoint()
            entered = True
        write_status(out, scene, "running", r.step)
        try:
            wall, nsteps = r.loop(entered=entered)
        except _Killed:
            r.gsd.flush()
            r.log.flush()
            raise
        finally:
            # the log first: the trajectory is then the newest file of the run directory
            r.log.close()
            r.gsd.close()
        write_status(out, scene, "complete", r.step, wall=wall)
        return r.result(wall=wall, steps_run=nsteps, resumed=resumed)

    def pair_forces_on(self, scene, stage, pos, typ, box, *, vel=None):
        return pair_forces_on(scene, stage, pos, typ, box, vel=vel)
