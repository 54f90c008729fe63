"""The embedded engine: set-up from a scene, the stage loop, GSD output, checkpoints and resume."""

from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import check_choice
from ..errors import GelnetError, GelnetWarning, InvalidInputError, MissingDependencyError
from ..lib import numba_threads
from ._kernels_meta import (
    NPRM, NTAB, P_CRANGE, P_DT, P_HMIN, P_KAPPA, P_KT, T_A, T_FC, T_GAMMA, T_LUB, T_LUBCUT, T_MCUT, T_MORSE, T_RCC,
    T_RCD, T_RCUT,
)
from ._scene import ENGINES, Scene, load_scene

__all__ = ["run", "SimulationResult", "SimulationError", "Stage", "stages", "build_system", "pair_table",
           "contact_stability", "pair_forces_on"]

CHECKPOINT = "checkpoint.npz"
SCENE_FILE = "scene.toml"
STATUS_FILE = "run.json"
SKIN = 0.4
SKIN_EXPLICIT = 0.25
_CHECKPOINT_VERSION = 1


class SimulationError(GelnetError, RuntimeError):
    """A run cannot start or continue (existing output, mismatched checkpoint, unstable integration)."""


class _Killed(Exception):
    """Raised by the private ``_kill_at`` hook to simulate a kill between checkpoints (tests)."""


@dataclass(frozen=True)
class Stage:
    """One stage of a protocol as the engine runs it."""

    name: str
    n_steps: int
    kT: float
    D0: float
    kappa: float
    rate: float


def stages(scene: Scene) -> list[Stage]:
    """The protocol as a list of stages: equilibrate (D0 = 0), gelate, [quench], [shear]."""
    p, ia = scene.protocol, scene.interactions
    dt = p.dt
    kT, kappa = ia.kT, ia.kappa
    D0_kT = ia.D0_kT
    out = [
        Stage("equilibrate", int(round(p.equilibrate / dt)), kT, 0.0, kappa, 0.0),
        Stage("gelate", int(round(p.gelate / dt)), kT, D0_kT * kT, kappa, 0.0),
    ]
    if p.quench is not None:
        kT = p.quench.kT if p.quench.kT is not None else kT
        kappa = p.quench.kappa if p.quench.kappa is not None else kappa
        out.append(Stage("quench", int(round(p.quench.time / dt)), kT, D0_kT * ia.kT, kappa, 0.0))
    if p.shear is not None:
        kappa = p.shear.kappa if p.shear.kappa is not None else kappa
        rate = scene.shear_rate
        if p.shear.relax > 0:
            # the gel re-equilibrates at the shear's kappa before the flow starts (issue 14)
            out.append(Stage("relax", int(round(p.shear.relax / dt)), kT, D0_kT * ia.kT, kappa, 0.0))
        out.append(Stage("shear", int(math.ceil(p.shear.strain / (rate * dt) - 1e-9)), kT, D0_kT * ia.kT, kappa, rate))
    return out


def build_system(scene: Scene) -> dict:
    """Types, radii, masses and Stokes frictions of the scene's particles (before placement).

    Returns a dict with ``types`` (names), ``typ`` (N,) int64, ``radii``, ``mass``, ``zeta`` (N,) float64 and
    ``n_colloids``. Colloids come first (small, then large), solvent beads ("W") last.
    """
    sy, ia = scene.system, scene.interactions
    ns, nl = sy.n_small, sy.n_large
    types = ["S", "L"]
    typ = np.r_[np.zeros(ns, np.int64), np.ones(nl, np.int64)]
    a_type = [sy.a_small, sy.a_large]
    nw = 0
    if scene.fidelity == "explicit":
        types.append("W")
        v_col = 4 / 3 * math.pi * (ns * sy.a_small**3 + nl * sy.a_large**3)
        nw = int(round(sy.rho * (sy.volume - v_col)))
        typ = np.r_[typ, np.full(nw, 2, np.int64)]
        a_type.append(0.0)
    radii = np.asarray(a_type)[typ]
    mass = np.where(typ == 2, sy.solvent_mass, sy.rho * 4 / 3 * np.pi * radii**3)
    if scene.fidelity == "implicit":
        zeta = 6 * np.pi * ia.eta0 * radii
    else:
        zeta = np.zeros(len(typ))
    return {"types": types, "typ": typ, "radii": radii.astype(np.float64), "mass": mass.astype(np.float64),
            "zeta": zeta.astype(np.float64), "n_colloids": ns + nl, "a_type": np.asarray(a_type)}


def pair_table(scene: Scene, stage: Stage) -> tuple[np.ndarray, np.ndarray]:
    """The (NTAB, T, T) pair table and (NPRM,) scalars of a stage (see _kernels for the layout)."""
    sy, ia = scene.system, scene.interactions
    explicit = scene.fidelity == "explicit"
    a = [sy.a_small, sy.a_large] + ([0.0] if explicit else [])
    nt = len(a)
    tab = np.zeros((NTAB, nt, nt))
    rc = ia.dpd_rc
    for ti in range(nt):
        for tj in range(nt):
            ai, aj = a[ti], a[tj]
            colloid_pair = ai > 0 and aj > 0
            cuts = [0.0]
            if colloid_pair:
                if ia.morse and stage.D0 > 0:
                    tab[T_MORSE, ti, tj] = stage.D0 * (ai + aj) / 2
                    tab[T_MCUT, ti, tj] = ia.morse_cutoff / stage.kappa
                    cuts.append(tab[T_MCUT, ti, tj])
                if ia.contact and ia.contact_fc_kT > 0:
                    tab[T_FC, ti, tj] = ia.contact_fc_kT * ia.kT * ((ai + aj) / 2) ** 3
                    cuts.append(ia.contact_range)
                if ia.lubrication:
                    tab[T_LUB, ti, tj] = 3 * np.pi / 8 * ia.eta0 * (ai + aj) ** 2
                    tab[T_LUBCUT, ti, tj] = ia.lubrication_cutoff
                    cuts.append(ia.lubrication_cutoff)
                if ia.dpd and ia.dpd_gamma > 0:
                    tab[T_GAMMA, ti, tj] = ia.dpd_gamma
                    tab[T_RCD, ti, tj] = rc
                    cuts.append(rc)
            elif ia.dpd:
                ac = max(ai, aj)  # 0 for solvent-solvent
                rsc = (rc**3 + ac**3) ** (1 / 3)
                hc = rsc - ac  # cutoff on h: r_c for W-W, r_sc - a for colloid-W
                tab[T_A, ti, tj] = ia.dpd_A_kT * stage.kT / rsc
                tab[T_RCC, ti, tj] = hc
                tab[T_GAMMA, ti, tj] = ia.dpd_gamma
                tab[T_RCD, ti, tj] = hc
                cuts.append(hc)
            tab[T_RCUT, ti, tj] = max(cuts)
    prm = np.zeros(NPRM)
    prm[P_KAPPA] = stage.kappa
    prm[P_CRANGE] = ia.contact_range
    prm[P_HMIN] = ia.lubrication_hmin
    prm[P_KT] = stage.kT
    prm[P_DT] = scene.protocol.dt
    return tab, prm


def pair_forces_on(scene: Scene, stage: Stage, pos: np.ndarray, typ: np.ndarray, box, *,
                   vel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    >>> sc = gs.load_scene("demo")                                          # doctest: +SKIP
    >>> f, w = pair_forces_on(sc, stages(sc)[1], pos, typ, gelnet.Box.cube(sc.system.L))  # doctest: +SKIP
    """
    from .. import _validation as V
    from ..errors import InvalidInputError
    from . import _kernels as K

    where = "gelnet.sim._engine.pair_forces_on"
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
    tab, prm = pair_table(scene, stage)
    prm = prm.copy()
    prm[P_KT] = 0.0  # the noise amplitude only: A, gamma, mu are set from the stage's kT in the table
    radii = a_type[typ]
    skin = 0.1
    with _engine_threads(n):
        pi, pj = K.build_pairs(pos, typ, radii, b, tab, skin)
        force = np.zeros((n, 3))
        virial = np.zeros(6)
        K.pair_forces(pos, vel, typ, radii, pi, pj, b, tab, prm, 0, 0, force, virial, float(stage.rate))
    return force, virial


@dataclass(frozen=True)
class SimulationResult:
    """What a finished run produced.

    Attributes
    ----------
    run_id : str
    directory, trajectory, log, scene_file : pathlib.Path
    n_particles, n_colloids, n_steps : int
    wall_time : float
        Seconds of this invocation (a resumed run counts only the resumed part).
    particle_steps_per_second : float
    resumed : bool
    """

    run_id: str
    directory: Path
    trajectory: Path
    log: Path
    scene_file: Path
    n_particles: int
    n_colloids: int
    n_steps: int
    wall_time: float
    particle_steps_per_second: float
    resumed: bool

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame([{k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()}])


# ---------------------------------------------------------------------- GSD helpers
def _open_gsd(path, mode):
    import gsd.hoomd

    return gsd.hoomd.open(str(path), mode)


def _truncate_gsd(path: Path, n: int) -> None:
    """Keep the first ``n`` frames of a GSD file (atomically); frames written after a checkpoint go."""
    import gsd.hoomd

    if not path.exists():
        if n:
            raise SimulationError(f"{path} is missing but the checkpoint records {n} frames in it.")
        return
    with gsd.hoomd.open(str(path), "r") as src:
        if len(src) == n:
            return
        if len(src) < n:
            raise SimulationError(f"{path} holds {len(src)} frames but the checkpoint records {n}; it was damaged.")
        tmp = path.with_name(path.name + ".tmp")
        with gsd.hoomd.open(str(tmp), "w") as dst:
            for k in range(n):
                dst.append(src[k])
    os.replace(tmp, path)


class _Run:
    """Mutable state of one engine run (private)."""

    def __init__(self, scene: Scene, out: Path, *, progress: bool):
        self.scene = scene
        self.out = out
        self.progress = progress
        self.sysd = build_system(scene)
        self.stages = stages(scene)
        self.dt = scene.protocol.dt
        self.seed = scene.protocol.seed
        n = len(self.sysd["typ"])
        self.n = n
        L = scene.system.L
        self.box = np.array([L, L, L, 0.0])
        self.state = np.zeros(6)  # strain, rate, strain_at_build, rebuilds, epot, flips
        self.virial = np.zeros(6)
        self.step = 0
        self.stage_index = 0
        self.n_frames = 0
        self.n_logs = 0
        self.pos = self.vel = self.force = self.image = self.disp = None
        self.pi = self.pj = None
        self.tab = self.prm = None
        self.zeta = None
        # beads move ~10x faster than colloids and dominate the pair count, which grows as (r_c + skin)^3:
        # a thinner skin for the explicit solvent (measured optimum 0.2-0.3 at rho = 3, L = 15)
        self.base_skin = SKIN_EXPLICIT if scene.fidelity == "explicit" else SKIN
        self.tuner = _ThreadTuner()
        self.skin = self.base_skin
        self.gsd = self.log = None
        self.last_frame_step = -1
        self.last_log_step = -1

    # -------------------------------------------------------------- initial condition
    def place(self):
        from ._placement import random_placement

        sc = self.scene
        rng = np.random.default_rng(self.seed)
        nc = self.sysd["n_colloids"]
        L = sc.system.L
        pos = np.empty((self.n, 3))
        pos[:nc] = random_placement(L, self.sysd["radii"][:nc], min_gap=sc.system.min_gap, seed=rng)
        if self.n > nc:
            pos[nc:] = _place_solvent(pos[:nc], self.sysd["radii"][:nc], self.n - nc, L, rng)
        m = self.sysd["mass"]
        vel = rng.standard_normal((self.n, 3)) * np.sqrt(sc.interactions.kT / m)[:, None]
        vel -= (m[:, None] * vel).sum(axis=0) / m.sum()
        self.pos, self.vel = pos, vel
        self.force = np.zeros((self.n, 3))
        self.image = np.zeros((self.n, 3), dtype=np.int64)
        self.disp = np.zeros((self.n, 3))

    # -------------------------------------------------------------- kernels
    def _k(self):
        from . import _kernels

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
                                             self.pi, self.pj, self.box, self.tab, self.prm, st.rate, self.seed,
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
            try:
                while self.step < end:
                    k = tuner.pick(kmax)
                    m = min(end - self.step, tuner.slice_steps(k))
                    numba.set_num_threads(k)
                    t0 = time.perf_counter()
                    self._steps(m)
                    tuner.record(k, (time.perf_counter() - t0) / m)
            finally:
                numba.set_num_threads(kmax)
        if not np.all(np.isfinite(self.pos[:4])) or not np.isfinite(self.state[4]):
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

    def _log_dict(self):
        P, T = self.pressure_tensor()
        st = self.stages[min(self.stage_index, len(self.stages) - 1)]
        return {
            "md/compute/ThermodynamicQuantities/pressure_tensor": P.astype(np.float64),
            "md/compute/ThermodynamicQuantities/pressure": np.array([(P[0] + P[3] + P[5]) / 3]),
            "md/compute/ThermodynamicQuantities/kinetic_temperature": np.array([T]),
            "md/compute/ThermodynamicQuantities/potential_energy": np.array([self.state[4]]),
            "gelnet/strain": np.array([self.state[0]]),
            "gelnet/shear_rate": np.array([self.state[1]]),
            "gelnet/shear_stress": np.array([-P[1]]),
            "gelnet/stage": np.array([self.stage_index], dtype=np.int64),
            "gelnet/kappa": np.array([st.kappa]),
            "gelnet/time": np.array([self.step * self.dt]),
            "gelnet/momentum": (self.sysd["mass"][:, None] * self.vel).sum(axis=0),
        }

    def _gsd_frame(self, with_particles: bool):
        import gsd.hoomd

        f = gsd.hoomd.Frame()
        f.configuration.step = int(self.step)
        f.configuration.box = [self.box[0], self.box[1], self.box[2], self.box[3], 0.0, 0.0]
        if with_particles:
            s = self.sysd
            f.particles.N = self.n
            f.particles.types = list(s["types"])
            f.particles.typeid = s["typ"].astype(np.uint32)
            f.particles.diameter = (2 * s["radii"]).astype(np.float32)
            f.particles.mass = s["mass"].astype(np.float32)
            f.particles.position = self.pos.astype(np.float32)
            f.particles.velocity = self.vel.astype(np.float32)
            f.particles.image = self.image.astype(np.int32)
        f.log = self._log_dict()
        return f

    def write_frame(self):
        if self.last_frame_step == self.step:
            return
        self.gsd.append(self._gsd_frame(True))
        self.n_frames += 1
        self.last_frame_step = self.step

    def write_log(self):
        if self.last_log_step == self.step:
            return
        self.log.append(self._gsd_frame(False))
        self.n_logs += 1
        self.last_log_step = self.step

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
        _truncate_gsd(self.out / self.scene.output.gsd, self.n_frames)
        _truncate_gsd(self.out / self.scene.output.log, self.n_logs)
        if self.stage_index < len(self.stages):
            self.tab, self.prm = pair_table(self.scene, self.stages[self.stage_index])
            self.zeta = self.stage_zeta()
            self.skin = stage_skin(self.stages[self.stage_index], self.dt, self.box[1], base=self.base_skin)

    # -------------------------------------------------------------- main loop
    def loop(self, *, entered: bool, kill_at=None):
        return stage_loop(self, entered=entered, kill_at=kill_at, label="gelnet simulate")


def stage_loop(r, *, entered: bool, kill_at=None, label: str = "gelnet simulate"):
    """The protocol loop shared by the engines' runners (embedded, LAMMPS).

    ``r`` has ``scene``, ``stages``, ``stage_index``, ``step``, ``progress`` and the methods ``enter_stage()``
    (set up the stage; also writes the first frame at step 0 where the engine needs it), ``advance(n)``,
    ``write_frame()``, ``write_log()``, ``checkpoint()``. Output and checkpoint periods, the kill hook of the
    resume tests and the progress/ETA line are handled here once. Returns (wall seconds, steps run).
    """
    o = r.scene.output
    total = sum(s.n_steps for s in r.stages)
    t0 = time.perf_counter()
    step0 = r.step
    last_print = t0
    stage_start = sum(s.n_steps for s in r.stages[: r.stage_index])
    mid_stage = entered
    while r.stage_index < len(r.stages):
        st = r.stages[r.stage_index]
        end = stage_start + st.n_steps
        if not mid_stage:
            r.enter_stage()
        mid_stage = False
        fp = o.shear_frame_period if (st.rate and o.shear_frame_period) else o.frame_period
        lp = o.shear_log_period if (st.rate and o.shear_log_period) else o.log_period
        while r.step < end:
            nxt = min(end, _next_multiple(r.step, fp), _next_multiple(r.step, lp),
                      _next_multiple(r.step, o.checkpoint_period), r.step + 5000)
            r.advance(nxt - r.step)
            if r.step % fp == 0:
                r.write_frame()
            if r.step % lp == 0:
                r.write_log()
            if r.step % o.checkpoint_period == 0 and r.step < end:
                r.checkpoint()
            if kill_at is not None and r.step >= kill_at:
                raise _Killed(r.step)
            now = time.perf_counter()
            if r.progress and now - last_print > 2.0:
                last_print = now
                rate = (r.step - step0) / (now - t0)
                eta = (total - r.step) / max(rate, 1e-9)
                print(f"[{label}] {st.name:<11s} step {r.step:>9d}/{total} "
                      f"{rate:8.0f} steps/s  ETA {_fmt_time(eta)}", file=sys.stderr, flush=True)
        r.write_frame()
        r.write_log()
        r.stage_index += 1
        stage_start = end
        r.checkpoint()
    return time.perf_counter() - t0, r.step - step0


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
#: system is too short to pay for waking threads three times (and on a loaded machine a descheduled thread
#: stalls every step). Results do not depend on the thread count either way.
PARALLEL_MIN_PARTICLES = 5000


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


def _next_multiple(step, period):
    return (step // period + 1) * period


def _fmt_time(seconds):
    seconds = int(max(seconds, 0))
    return f"{seconds // 3600:d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _place_solvent(colloid_pos, colloid_radii, n, L, rng):
    """``n`` solvent beads on a jittered simple-cubic lattice outside every colloid.

    Random (ideal-gas) bead positions carry ~3 kT per bead of excess DPD repulsion at rho = 3 and
    A = 25 kT, which heats the fluid for several time units; lattice sites start near the fluid's
    energy. Sites inside colloids are dropped and ``n`` of the rest chosen at random.
    """
    from scipy.spatial import cKDTree

    free = 1.0 - float(np.sum(4 / 3 * np.pi * colloid_radii**3)) / L**3
    # ~80 % of the sites filled: vacancies and jitter keep it disordered, and its DPD energy is close to the
    # equilibrium fluid's at rho = 3, A = 25 kT (a full lattice is lower and melts slowly, cooling the fluid)
    m = int(np.ceil((n / (0.8 * max(free, 1e-3))) ** (1 / 3)))
    while True:
        g = (np.arange(m) + 0.5) / m * L - L / 2
        sites = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
        ok = np.ones(len(sites), bool)
        if len(colloid_pos):
            tree = cKDTree(np.mod(sites + L / 2, L), boxsize=L)
            for c, a in zip(colloid_pos, colloid_radii):
                for k in tree.query_ball_point(np.mod(c + L / 2, L), a):
                    ok[k] = False
        sites = sites[ok]
        if len(sites) >= n:
            break
        m += 1
    pick = np.sort(rng.choice(len(sites), size=n, replace=False))
    jitter = (rng.random((n, 3)) - 0.5) * 0.3 * (L / m)
    out = sites[pick] + jitter
    return out - L * np.floor(out / L + 0.5)


def contact_stability(scene: Scene) -> float:
    r"""The largest Verlet stability number omega dt of the contact repulsion over the scene's colloid pairs.

    omega = sqrt(k_max / mu) with k_max = 3 f_c s^3 / delta_c (the stiffness just inside the contact range,
    s = (a_i + a_j)/2) and mu the pair's reduced mass. Velocity Verlet is stable for omega dt < 2; the paper's
    dt = 1e-3 gives 0.95 (small-large pairs). Returns 0 when the contact term is off.
    """
    ia, sy = scene.interactions, scene.system
    if not ia.contact or ia.contact_fc_kT == 0:
        return 0.0
    radii = [a for a, n in ((sy.a_small, sy.n_small), (sy.a_large, sy.n_large)) if n]
    worst = 0.0
    for ai in radii:
        for aj in radii:
            k = 3 * ia.contact_fc_kT * ia.kT * ((ai + aj) / 2) ** 3 / ia.contact_range
            mi, mj = sy.colloid_mass(ai), sy.colloid_mass(aj)
            worst = max(worst, math.sqrt(k * (mi + mj) / (mi * mj)) * scene.protocol.dt)
    return worst


def check_same_run(out: Path, scene: Scene) -> None:
    """Refuse to resume ``out`` with another scene than the one it holds (run ids differ)."""
    old = out / SCENE_FILE
    if old.exists():
        prev = Scene.from_toml(old)
        if prev.run_id != scene.run_id:
            raise SimulationError(
                f"{out} holds run {prev.run_id} ({prev.name}); this scene is run {scene.run_id}. "
                "Resume with the same scene, or choose another --out."
            )


def check_fresh_out(out: Path, scene: Scene, *markers: Path) -> None:
    """Refuse to start a new run in ``out`` when it already holds one: its trajectory or any of ``markers``
    (the engine's checkpoint, status file) exists."""
    if (out / scene.output.gsd).exists() or any(m.exists() for m in markers):
        raise SimulationError(
            f"{out} already holds a run. Pass resume=True (--resume) to continue or finish it, or choose another "
            "out directory."
        )


def _default_out(scene: Scene) -> Path:
    return Path("runs") / f"{scene.name}-{scene.run_id}"


def run(scene, *, engine: str | None = None, out=None, resume: bool = False, progress: bool = False,
        engine_options: dict | None = None, _kill_at: int | None = None) -> SimulationResult:
    """Run a scene: place, equilibrate, gel, [quench], [shear]; write GSD, log and checkpoints.

    Parameters
    ----------
    scene : Scene, dict, shipped scene name or path to a TOML file
    engine : {"embedded", "lammps", "hoomd"} or None
        Overrides ``scene.engine``. Only "embedded" runs in this version.
    out : path or None
        Run directory (default ``runs/<name>-<run_id>``). It receives scene.toml, the trajectory GSD
        (HOOMD schema: types, typeid, diameter, mass, image, position, velocity; box with tilt; log
        quantities ``md/compute/ThermodynamicQuantities/pressure_tensor`` and ``gelnet/strain``), the log GSD
        (one row per ``log_period``), checkpoint.npz and run.json.
    resume : bool
        Continue from the directory's checkpoint (same run id required); frames written after that
        checkpoint are dropped, and the run continues the same trajectory bit for bit. Without it an
        existing run in ``out`` raises :class:`SimulationError`.
    progress : bool
        Print progress and ETA to stderr every ~2 s.
    engine_options : dict, optional
        Keyword options of the other engines: for "lammps" ``np`` (MPI ranks, default 1),
        ``drop_lubrication`` (run a lubricated scene as CM-DPD without squeeze lubrication), ``neighbor``
        ("multi" or "bin"), ``timeout``; for "hoomd" ``device`` ("auto", "cpu", "gpu") and ``backend`` ("auto", "authors", "stock"). See
        ``gelnet.sim._lammps.run_lammps`` and ``gelnet.sim._hoomd.run_hoomd``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        Existing output without ``resume``, a checkpoint of another scene, or an unstable integration.
    MissingDependencyError
        For the "lammps" engine without the ``lammps`` wheel (``pip install 'gelnet[lammps]'``) and the "hoomd"
        engine without HOOMD-blue (conda-forge only).

    Warns
    -----
    GelnetWarning
        When ``protocol.dt`` puts the contact repulsion at omega dt > 1.5 (:func:`contact_stability`).

    Notes
    -----
    Cost O(N) per step (Verlet pair list from a multi-type cell list). The force kernels are numba
    (compiled on first use, cached on disk) and multi-threaded (numba's thread count; one thread below
    ``PARALLEL_MIN_PARTICLES``, and the faster of 1 and k threads as measured while running): the results are
    bit-identical for any number of threads. Their numpy twins in ``gelnet.sim._reference`` are the test
    references.
    Timings: docs/sim.md.

    Examples
    --------
    >>> res = run({"name": "tiny", "system": {"L": 14.0}, "protocol": {"equilibrate": 0.01, "gelate": 0.01}},
    ...           out=tmp_path / "tiny")  # doctest: +SKIP
    """
    scene = load_scene(scene)
    engine = scene.engine if engine is None else engine
    check_choice(engine, "engine", "gelnet.sim.run", ENGINES)
    opts = dict(engine_options or {})
    if engine == "hoomd":
        from ._hoomd import run_hoomd

        return run_hoomd(scene, out=_default_out(scene) if out is None else out, resume=resume, progress=progress,
                         **opts)
    if engine == "lammps":
        from ._lammps import run_lammps

        return run_lammps(scene, out=out, resume=resume, progress=progress, _kill_at=_kill_at, **opts)
    if opts:
        raise InvalidInputError(
            f"The 'engine_options' parameter of gelnet.sim.run is for the lammps and hoomd engines; the embedded "
            f"engine takes none. Got {sorted(opts)} instead (its thread count is numba's: NUMBA_NUM_THREADS)."
        )
    if engine != "embedded":
        raise MissingDependencyError(
            f"The {engine!r} engine is not available in this version of gelnet (planned: see docs/sim.md, "
            "'What is left'). Use engine='embedded'."
        )
    stab = contact_stability(scene)
    if stab > 1.5:
        warnings.warn(
            f"protocol.dt = {scene.protocol.dt:g} puts the stiff contact repulsion at omega dt = {stab:.2f} (velocity "
            "Verlet is unstable above 2 and inaccurate well before): use dt <= "
            f"{scene.protocol.dt * 1.0 / stab:.2g} for omega dt <= 1.",
            GelnetWarning, stacklevel=2,
        )
    out = _default_out(scene) if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ck = out / CHECKPOINT
    r = _Run(scene, out, progress=progress)
    if resume and ck.exists():
        check_same_run(out, scene)
        r.restore()
        entered = r.step > sum(s.n_steps for s in r.stages[: r.stage_index])
        r.gsd = _open_gsd(out / scene.output.gsd, "a")
        r.log = _open_gsd(out / scene.output.log, "a")
        resumed = True
    else:
        # with resume=True and no checkpoint yet (killed during placement) the run starts afresh
        if not resume:
            check_fresh_out(out, scene, ck)
        scene.write(out / SCENE_FILE)
        r.place()
        r.gsd = _open_gsd(out / scene.output.gsd, "w")
        r.log = _open_gsd(out / scene.output.log, "w")
        r.enter_stage()
        r.write_frame()
        r.write_log()
        r.checkpoint()
        entered = True
        resumed = False
    _write_status(out, scene, "running", r.step)
    try:
        wall, nsteps = r.loop(entered=entered, kill_at=_kill_at)
    except _Killed:
        r.gsd.flush()
        r.log.flush()
        raise
    finally:
        # the log first: the trajectory is then the newest file of the run directory
        r.log.close()
        r.gsd.close()
    _write_status(out, scene, "complete", r.step, wall=wall)
    return SimulationResult(
        run_id=scene.run_id, directory=out, trajectory=out / scene.output.gsd, log=out / scene.output.log,
        scene_file=out / SCENE_FILE, n_particles=r.n, n_colloids=r.sysd["n_colloids"], n_steps=r.step,
        wall_time=wall, particle_steps_per_second=r.n * nsteps / max(wall, 1e-12), resumed=resumed,
    )


def _write_status(out: Path, scene: Scene, status: str, step: int, wall: float | None = None):
    d = {"run_id": scene.run_id, "name": scene.name, "status": status, "step": int(step)}
    if wall is not None:
        d["wall_time_s"] = round(wall, 3)
    tmp = out / (STATUS_FILE + ".tmp")
    tmp.write_text(json.dumps(d, indent=1))
    os.replace(tmp, out / STATUS_FILE)
