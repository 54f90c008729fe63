"""The engine protocol, the run state and stage loop the engines share, and :func:`run` (the dispatcher).

An engine (:class:`Engine`) is a name, the ``engine_options`` it takes, an availability check
(:meth:`Engine.require`, one :func:`require_module` for every optional engine package), :meth:`Engine.run` written
once here (load the scene, check it and the options before touching the directory, make the run directory, then
the engine's :meth:`Engine.execute`) and :meth:`Engine.pair_forces_on` (deterministic forces on one configuration,
the interface the cross-engine oracles and ``gelnet selftest`` use).

:class:`RunState` is the mutable state of one run with the parts every engine that steps through
:func:`stage_loop` shares: the seeded start, the trajectory and log frames, the output bookkeeping. The embedded
and LAMMPS runs extend it; HOOMD-blue keeps its own step counter and writer (:mod:`.hoomd`).

Imports: ``base`` imports :mod:`..scene`, :mod:`..protocol`, :mod:`..rundir`; the engines import ``base``; nothing
here imports an engine.
"""

from __future__ import annotations

import importlib
import sys
import time
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from ..._validation import check_choice
from ...errors import InvalidInputError, MissingDependencyError, OutputError
from ..protocol import build_system, initial_state, stages
from ..rundir import (SimulationResult, check_fresh_out, check_same_run, default_out, finished_run, gsd_frame,
                      log_entries, result)
from ..scene import Scene, load_scene
from . import ENGINES, get_engine

__all__ = ["Engine", "RunState", "require_module", "stage_loop", "begin", "run"]


class _Killed(Exception):
    """Raised by the stage loop at step ``_KILL_AT`` to simulate a kill between checkpoints (tests)."""


#: test hook (monkeypatch it): :func:`stage_loop` raises :class:`_Killed` once a run reaches this step
_KILL_AT: int | None = None


def require_module(modules, what: str, hint: str):
    """Import ``modules`` (a name or names) and return the first, or raise MissingDependencyError.

    The one place where sim/ turns a missing optional package into an error: "{what} ({why}). {hint}".
    """
    names = [modules] if isinstance(modules, str) else list(modules)
    try:
        found = [importlib.import_module(m) for m in names]
    except ImportError as exc:
        raise MissingDependencyError(f"{what} ({exc}). {hint}") from None
    return found[0]


class Engine(ABC):
    """One simulation engine. Subclasses set :attr:`name`, :attr:`options`, :attr:`missing` and implement
    :meth:`prepare`, :meth:`execute` and :meth:`pair_forces_on`; :meth:`require` where they need a package."""

    #: the name in the registry (:data:`gelnet.sim.engines.ENGINES`)
    name: str = ""
    #: keyword options of :meth:`run` (``engine_options`` of :func:`gelnet.sim.run`)
    options: tuple = ()
    #: the reason :meth:`available` gives when :meth:`require` fails
    missing: str = ""
    #: the file in the run directory that a resume continues from (the CLI's Ctrl-C message checks it)
    checkpoint: str = ""

    def require(self) -> None:
        """Import what the engine needs, or raise MissingDependencyError saying how to install it."""

    def available(self) -> tuple[bool, str]:
        """(True, "") when the engine can run here, else (False, the reason with the install hint)."""
        try:
            self.require()
        except MissingDependencyError:
            return False, self.missing
        return True, ""

    def run(self, scene, *, out=None, resume: bool = False, progress: bool = False, **options) -> SimulationResult:
        """Run ``scene`` into ``out`` (default ``runs/<name>-<run_id>``); see :func:`gelnet.sim.run`."""
        scene = load_scene(scene)
        unknown = sorted(set(options) - set(self.options))
        if unknown and self.options:
            raise InvalidInputError(
                f"Unknown engine_options {unknown} for the {self.name} engine of gelnet.sim.run; it takes "
                f"{', '.join(self.options)} (docs/sim.md).")
        setup = self.prepare(scene, **options)
        out = default_out(scene) if out is None else Path(out)
        if resume:
            done = finished_run(out, scene, sum(s.n_steps for s in stages(scene)))
            if done is not None:
                return done
        if out.exists() and not out.is_dir():
            raise OutputError(f"The run directory {str(out)!r} is an existing file, not a directory. Pass --out (out=) "
                              f"naming a directory, or move the file.")
        out.mkdir(parents=True, exist_ok=True)
        return self.execute(scene, out, setup, resume=resume, progress=progress)

    @abstractmethod
    def prepare(self, scene: Scene, **options):
        """Check the options and what the engine can do with the scene, before the run directory is touched;
        return what :meth:`execute` needs (warnings are issued here, ``stacklevel=4``: the caller of ``run``)."""

    @abstractmethod
    def execute(self, scene: Scene, out: Path, setup, *, resume: bool, progress: bool) -> SimulationResult:
        """Start or resume the run in ``out`` (which exists)."""

    @abstractmethod
    def pair_forces_on(self, scene, stage, pos, typ, box, *, vel=None, **options):
        """Deterministic pair forces (N, 3) and pair virial (6,) of ``scene``'s law in ``stage`` (kT = 0)."""


def begin(out: Path, scene: Scene, resume: bool, checkpoint: Path, *markers: Path) -> bool:
    """Whether the run resumes from ``checkpoint``; refuses a fresh start in a directory holding a run.

    With ``resume`` and no checkpoint yet (killed during placement) the run starts afresh. A resume refuses a
    directory that holds another scene's run (its scene.toml has another run id), for every engine.
    """
    if resume and checkpoint.exists():
        check_same_run(out, scene)
        return True
    if not resume:
        check_fresh_out(out, scene, checkpoint, *markers)
    return False


class RunState:
    """Mutable state of one run stepped by :func:`stage_loop` (extended by the embedded and LAMMPS runs).

    Subclasses provide ``enter_stage()``, ``advance(n)``, ``checkpoint()`` and ``pressure_tensor()`` (pressure
    tensor (6,) in HOOMD order and kinetic temperature).
    """

    label = "gelnet simulate"  # of the progress lines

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
        self.gsd = self.log = None
        self.last_frame_step = -1
        self.last_log_step = -1

    def place(self):
        """The seeded start (:func:`gelnet.sim.protocol.initial_state`), zero forces, images, displacements."""
        self.pos, self.vel = initial_state(self.scene, self.sysd)
        self.force = np.zeros((self.n, 3))
        self.image = np.zeros((self.n, 3), dtype=np.int64)
        self.disp = np.zeros((self.n, 3))

    def result(self, *, wall: float, steps_run: int, resumed: bool) -> SimulationResult:
        return result(self.scene, self.out, n_particles=self.n, n_colloids=self.sysd["n_colloids"],
                      n_steps=self.step, wall=wall, steps_run=steps_run, resumed=resumed)

    # -------------------------------------------------------------- output
    def pressure_tensor(self):
        raise NotImplementedError

    def frame_box(self) -> list:
        return [self.box[0], self.box[1], self.box[2], self.box[3], 0.0, 0.0]

    def _log_dict(self):
        P, T = self.pressure_tensor()
        st = self.stages[min(self.stage_index, len(self.stages) - 1)]
        return log_entries(P=P.astype(np.float64), T=T, potential_energy=self.state[4], strain=self.state[0],
                           rate=self.state[1], stage=self.stage_index, kappa=st.kappa, time=self.step * self.dt,
                           momentum=(self.sysd["mass"][:, None] * self.vel).sum(axis=0))

    def _gsd_frame(self, with_particles: bool):
        if with_particles:
            return gsd_frame(int(self.step), self.frame_box(), self._log_dict(), sysd=self.sysd, pos=self.pos,
                             vel=self.vel, image=self.image)
        return gsd_frame(int(self.step), self.frame_box(), self._log_dict())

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

    def loop(self, *, entered: bool):
        # the scene and seed in every progress line: runs side by side (gelnet reproduce) interleave theirs
        label = f"{self.label} {self.scene.name} seed {self.scene.protocol.seed}"
        return stage_loop(self, entered=entered, label=label)


def stage_loop(r, *, entered: bool, label: str = "gelnet simulate"):
    """The protocol loop of the runs built on :class:`RunState` (embedded, LAMMPS).

    ``r`` has ``scene``, ``stages``, ``stage_index``, ``step``, ``progress`` and the methods ``enter_stage()``
    (set up the stage; also writes the first frame at step 0 where the engine needs it), ``advance(n)``,
    ``write_frame()``, ``write_log()``, ``checkpoint()``. Output and checkpoint periods, the kill hook of the
    resume tests (:data:`_KILL_AT`) and the progress/ETA line are handled here once. Returns (wall seconds, steps
    run).
    """
    o = r.scene.output
    total = sum(s.n_steps for s in r.stages)
    t0 = time.perf_counter()
    step0 = r.step
    last_print = t0
    stage_start = sum(s.n_steps for s in r.stages[: r.stage_index])
    mid_stage = entered
    kill_at = _KILL_AT
    while r.stage_index < len(r.stages):
        st = r.stages[r.stage_index]
        end = stage_start + st.n_steps
        if not mid_stage:
            r.enter_stage()
        mid_stage = False
        fp = o.shear_frame_period if (st.rate and o.shear_frame_period) else o.frame_period
        lp = o.shear_log_period if (st.rate and o.shear_log_period) else o.log_period
        while r.step < end:
            nxt = min(end, next_multiple(r.step, fp), next_multiple(r.step, lp),
                      next_multiple(r.step, o.checkpoint_period), r.step + 5000)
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
                      f"{rate:8.0f} steps/s  ETA {fmt_time(eta)}", file=sys.stderr, flush=True)
        r.write_frame()
        r.write_log()
        r.stage_index += 1
        stage_start = end
        r.checkpoint()
    return time.perf_counter() - t0, r.step - step0


def next_multiple(step, period):
    return (step // period + 1) * period


def fmt_time(seconds):
    seconds = int(max(seconds, 0))
    return f"{seconds // 3600:d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run(scene, *, engine: str | None = None, out=None, resume: bool = False, progress: bool = False,
        engine_options: dict | None = None) -> SimulationResult:
    """Run a scene: place, equilibrate, gel, [quench], [shear]; write GSD, log and checkpoints.

    Parameters
    ----------
    scene : Scene, dict, shipped scene name or path to a TOML file
    engine : {"embedded", "lammps", "hoomd"} or None
        Overrides ``scene.engine`` (the registry: :data:`gelnet.sim.engines.ENGINES`).
    out : path or None
        Run directory (default ``runs/<name>-<run_id>``). It receives scene.toml, the trajectory GSD
        (HOOMD schema: types, typeid, diameter, mass, image, position, velocity; box with tilt; log
        quantities ``md/compute/ThermodynamicQuantities/pressure_tensor`` and ``gelnet/strain``), the log GSD
        (one row per ``log_period``), the engine's checkpoint files and run.json.
    resume : bool
        Continue from the directory's checkpoint (same run id required); frames written after that
        checkpoint are dropped. The embedded engine continues the same trajectory bit for bit. Without it an
        existing run in ``out`` raises :class:`SimulationError`.
    progress : bool
        Print progress and ETA to stderr every ~2 s.
    engine_options : dict, optional
        Keyword options of the other engines: for "lammps" ``np`` (MPI ranks, default 1),
        ``drop_lubrication`` (run a lubricated scene as CM-DPD without squeeze lubrication), ``neighbor``
        ("multi" or "bin"), ``timeout``; for "hoomd" ``device`` ("auto", "cpu", "gpu") and ``backend`` ("auto",
        "authors", "stock"). See ``gelnet.sim.engines.lammps.run_lammps`` and
        ``gelnet.sim.engines.hoomd.run_hoomd``.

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
    Embedded engine: cost O(N) per step (Verlet pair list from a multi-type cell list). The force kernels are
    numba (compiled on first use, cached on disk) and multi-threaded (numba's thread count; one thread below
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
    return get_engine(engine).run(scene, out=out, resume=resume, progress=progress, **dict(engine_options or {}))
