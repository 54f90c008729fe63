"""The LAMMPS engine: a gelnet scene run through the ``lammps`` Python module (serial or ``mpirun -np N``).

The translation of the force law lives in :mod:`gelnet.sim.engines.lammps_script` (pure, no LAMMPS import). This
module loads LAMMPS (preloading the MPI library the ``lammps[mpi]`` wheel ships outside the loader's path),
evaluates forces on given configurations (:func:`pair_forces_on`, the engine interface) and runs protocols
(:func:`run_lammps`), writing the same run directory as the embedded engine (scene.toml, HOOMD-schema
trajectory.gsd and log.gsd, run.json) plus LAMMPS restart files for resuming.

Run as ``mpiexec -np N python -m gelnet.sim.engines.lammps --scene S.toml --out DIR`` for the distributed engine;
``run_lammps(..., np=N)`` does that for you.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from ..._validation import check_int
from ...box import Box
from ...errors import GelnetWarning, InvalidInputError, MissingDependencyError
from ..protocol import Stage, build_system, contact_stability, stages
from ..rundir import (
    SCENE_FILE, STATUS_FILE, SimulationError, SimulationResult, check_fresh_out, open_gsd, truncate_gsd,
    write_status, write_text_atomic,
)
from ..scene import Scene, load_scene
from . import lammps_script as LS
from .base import Engine, RunState, begin, require_module

__all__ = ["LammpsEngine", "pair_forces_on", "run_lammps", "mpi_library", "mpiexec", "lammps_available",
           "LAMMPS_CHECKPOINT"]

LAMMPS_CHECKPOINT = "lammps-checkpoint.json"
LAMMPS_LOG = "lammps.log"
_PIP = "pip install 'gelnet[lammps]'  (or: pip install 'lammps[mpi]')"
_MPI_PRELOADED = None
_TABLES: dict = {}  # the last contact table text (its generation costs ~0.3 s)
_CHECKPOINT_VERSION = 1
# LAMMPS pressure/virial vectors are xx, yy, zz, xy, xz, yz; HOOMD's are xx, xy, xz, yy, yz, zz
_TO_HOOMD = [0, 3, 4, 1, 5, 2]


# ---------------------------------------------------------------------- loading LAMMPS
def _dist_file(dist: str, name: str) -> str | None:
    """Absolute path of a file named ``name`` installed by the distribution ``dist`` (None if absent)."""
    import importlib.metadata as md

    try:
        files = md.distribution(dist).files or []
    except md.PackageNotFoundError:
        return None
    for f in files:
        if f.name == name:
            p = Path(f.locate()).resolve()
            if p.exists():
                return str(p)
    return None


def mpi_library() -> str | None:
    """Path of the ``libmpi.so.12`` that the ``lammps[mpi]`` wheel links against (None if not found).

    The wheel's MPI comes from the ``mpich`` wheel, which installs it in ``<prefix>/lib``, outside the dynamic
    loader's search path and outside the RPATH of ``liblammps.so``. Searched: the ``mpich`` distribution's file
    list, then ``<sys.prefix>/lib``.
    """
    path = _dist_file("mpich", "libmpi.so.12")
    if path:
        return path
    for prefix in {sys.prefix, sys.base_prefix}:
        p = Path(prefix) / "lib" / "libmpi.so.12"
        if p.exists():
            return str(p.resolve())
    return None


def mpiexec() -> str | None:
    """The MPI launcher matching the wheel's MPI (the ``mpich`` wheel's ``mpiexec``), else one on PATH."""
    return _dist_file("mpich", "mpiexec") or shutil.which("mpiexec") or shutil.which("mpirun")


def _preload_mpi() -> None:
    global _MPI_PRELOADED
    if _MPI_PRELOADED is not None:
        return
    path = mpi_library()
    if path:
        # RTLD_GLOBAL: liblammps.so's own dlopen then finds libmpi.so.12 among the loaded libraries
        ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    _MPI_PRELOADED = path or ""


def _lammps_module():
    """Import the ``lammps`` module lazily (MPI library preloaded), or raise MissingDependencyError."""
    lammps = require_module("lammps", "The LAMMPS engine needs the 'lammps' package", _PIP + ".")
    _preload_mpi()
    return lammps


def lammps_available() -> tuple[bool, str]:
    """(True, version) when LAMMPS loads with the packages the engine needs, else (False, the reason)."""
    try:
        lmp = _new_lammps()
    except (MissingDependencyError, OSError, SimulationError) as exc:
        return False, str(exc)
    try:
        missing = [p for p in ("DPD-BASIC", "LEPTON") if p not in lmp.installed_packages]
        if missing:
            return False, f"LAMMPS {lmp.version()} lacks the package(s) {missing}"
        return True, str(lmp.version())
    finally:
        lmp.close()


def _new_lammps(log: str | None = None):
    lammps = _lammps_module()
    args = ["-nocite", "-screen", "none", "-log", str(log) if log else "none"]
    try:
        return lammps.lammps(cmdargs=args)
    except OSError as exc:
        raise MissingDependencyError(
            f"The 'lammps' package is installed but its library does not load ({exc}). With the MPI wheel, "
            f"gelnet preloads {mpi_library() or 'libmpi.so.12 (not found)'}; reinstall with {_PIP}."
        ) from None


def _cmd(lmp, commands) -> None:
    if isinstance(commands, str):
        commands = [commands]
    for c in commands:
        try:
            lmp.command(c)
        except Exception as exc:  # LAMMPS raises plain Exception subclasses carrying its error text
            hint = ""
            if "table inner cutoff" in str(exc):
                hint = (f" Two colloids overlap deeper than the contact table reaches (h < -{LS.TABLE_DEPTH:g}): the "
                        "integration is unstable (lower protocol.dt) or the configuration has overlapping colloids.")
            raise SimulationError(f"LAMMPS rejected the command {c!r}: {exc}{hint}") from None


# ---------------------------------------------------------------------- shared set-up
def _as_box(box) -> Box:
    if isinstance(box, Box):
        return box
    b = np.asarray(box, dtype=np.float64).ravel()
    if b.size == 4:
        return Box(b[0], b[1], b[2], b[3])
    if b.size == 6:
        return Box(*b)
    raise InvalidInputError(f"The 'box' parameter of pair_forces_on must be a gelnet.Box or 4/6 HOOMD numbers. Got {box!r}.")


def _type_masses(scene) -> list[float]:
    sy = scene.system
    m = [sy.colloid_mass(sy.a_small), sy.colloid_mass(sy.a_large)]
    if scene.fidelity == "explicit":
        m.append(sy.solvent_mass)
    return m


def _start(lmp, scene, box: Box, *, neighbor: str = "multi", skin: float = 0.3):
    pre, post = LS.setup_commands(_type_masses(scene), skin=skin, neighbor=neighbor)
    _cmd(lmp, pre)
    _cmd(lmp, LS.box_commands(box, len(_type_masses(scene))))
    _cmd(lmp, post)


def _create_atoms(lmp, box: Box, pos, typ, vel=None):
    wrapped = box.wrap(pos)
    n = len(wrapped)
    ids = np.arange(1, n + 1)
    v = None if vel is None else np.ascontiguousarray(vel, dtype=np.float64).ravel()
    got = lmp.create_atoms(n, ids, (np.asarray(typ) + 1).tolist(), np.ascontiguousarray(wrapped).ravel(), v)
    if got != n or lmp.get_natoms() != n:
        raise SimulationError(f"LAMMPS created {lmp.get_natoms()} of {n} atoms (positions outside its box?).")


def _gather(lmp, name, dtype, count):
    data = lmp.gather_atoms(name, dtype, count)
    arr = np.ctypeslib.as_array(data).copy()
    return arr.reshape(-1, count) if count > 1 else arr


def _issue_pairs(lmp, scene, stage, *, table_dir: Path, rank: int = 0, contact: str = "table", **kw) -> None:
    """Write the contact table (rank 0) and issue the stage's pair_style / pair_coeff commands."""
    path = Path(table_dir) / "contact.table"
    if contact == "table" and rank == 0:
        key = (scene.run_id, stage, kw.get("drop_lubrication", False))
        if key not in _TABLES:
            _TABLES.clear()
            _TABLES[key] = LS.contact_table_text(scene, stage, drop_lubrication=key[2])
        text = _TABLES[key]
        if text is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(path, text)
    _cmd(lmp, LS.pair_commands(scene, stage, contact=contact, table_file=str(path), **kw))


def _seed(*parts) -> int:
    """A LAMMPS seed in [1, 9e8] (Marsaglia's RNG range) from integers, by splitmix64."""
    z = 0x9E3779B97F4A7C15
    for p in parts:
        z = (z ^ (int(p) & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        z ^= z >> 31
    return 1 + z % 899_999_999


# ---------------------------------------------------------------------- engine interface: forces
def pair_forces_on(scene, stage: Stage, pos, typ, box, *, vel=None, drop_lubrication: bool = False,
                   contact: str = "table", neighbor: str = "bin") -> tuple[np.ndarray, np.ndarray]:
    """Deterministic CM-DPD pair forces of a stage on one configuration, computed by LAMMPS.

    The DPD noise temperature is set to 0 (no random forces) and no Langevin bath is added; LAMMPS runs
    ``run 0`` and the forces and the pair virial are read back through its Python module.

    Parameters
    ----------
    scene : Scene (or anything :func:`gelnet.sim.load_scene` takes)
    stage : Stage
        One of :func:`gelnet.sim.stages` (its D0, kappa, kT and shear rate set the law).
    pos : (N, 3) float64
        Positions (any image; wrapped into ``box`` here).
    typ : (N,) int
        gelnet type ids: 0 = S, 1 = L, 2 = W (solvent bead, explicit fidelity).
    box : gelnet.Box
        Periodic box, possibly tilted (HOOMD tilt factors).
    vel : (N, 3) float64 or None
        Velocities for the dissipative terms (None: zero). Under a shear stage, images across the y faces move
        with v + n_y rate Ly x (Lees-Edwards through ``fix deform ... remap v``).
    drop_lubrication : bool
        Evaluate a lubricated scene's law without lubrication instead of raising.
    contact : {"table", "lepton"}
        How LAMMPS evaluates the contact repulsion: the table the runs use (default) or the exact lepton
        expression.
    neighbor : {"bin", "multi"}

    Returns
    -------
    forces : (N, 3) float64
    virial : (6,) float64
        sum over pairs of r_ij,a F_ij,b in HOOMD order (xx, xy, xz, yy, yz, zz), not divided by V.

    Raises
    ------
    MissingDependencyError
        Without the ``lammps`` package.
    gelnet.sim.engines.lammps_script.LubricationUnsupportedError
        For a stage with squeeze lubrication ("CM-DPD without squeeze lubrication").

    Notes
    -----
    Matches the embedded engine to ~1e-13 relative (docs/sim.md, "LAMMPS engine"). Cost: one LAMMPS instance
    per call (~20 ms plus O(N)).
    """
    scene = load_scene(scene)
    box = _as_box(box)
    pos = np.asarray(pos, dtype=np.float64)
    typ = np.asarray(typ, dtype=np.int64)
    if pos.ndim != 2 or pos.shape[1] != 3 or typ.shape != (len(pos),):
        raise InvalidInputError(f"pair_forces_on needs pos (N, 3) and typ (N,). Got {pos.shape} and {typ.shape}.")
    ntypes = len(_type_masses(scene))
    if len(typ) and (typ.min() < 0 or typ.max() >= ntypes):
        raise InvalidInputError(f"The 'typ' parameter of pair_forces_on must hold ids in [0, {ntypes}). Got {typ.max()}.")
    lmp = _new_lammps()
    try:
        tmpdir = tempfile.TemporaryDirectory(prefix="gelnet-lammps-")
        _start(lmp, scene, box, neighbor=neighbor)
        _create_atoms(lmp, box, pos, typ, vel)
        _issue_pairs(lmp, scene, stage, table_dir=Path(tmpdir.name), contact=contact, kT=0.0, seed=1,
                     drop_lubrication=drop_lubrication)
        if stage.rate:
            _cmd(lmp, f"fix lees all deform 1 xy erate {stage.rate!r} remap v flip no")
        _cmd(lmp, ["compute pvir all pressure NULL pair", "thermo_style custom step c_pvir[1]",
                   "run 0 start 0 stop 1000 post no"])
        f = _gather(lmp, "f", 1, 3)
        vol = box.volume
        w = np.asarray(lmp.numpy.extract_compute("pvir", 0, 1), dtype=np.float64)[_TO_HOOMD] * vol
    finally:
        lmp.close()
        tmpdir.cleanup()
    return f, w


# ---------------------------------------------------------------------- runs
class LammpsRun(RunState):
    """One LAMMPS run: the shared run state (placement, GSD frame/log writers, stage loop) driving LAMMPS."""

    label = "gelnet simulate lammps"

    def __init__(self, scene: Scene, out: Path, *, progress: bool, drop_lubrication: bool, neighbor: str,
                 contact: str = "table"):
        super().__init__(scene, out, progress=progress)
        self.contact = contact
        self.drop_lubrication = drop_lubrication
        self.neighbor = neighbor
        self.lmp = None
        self.rank = 0
        self.size = 1
        self.P = np.zeros(6)
        self.T = 0.0
        self.profile_rate = 0.0  # rate of the streaming profile rate (y - ylo) LAMMPS's frame carries
        self.frame_shift = 0.0  # accumulated x offset between LAMMPS's frame and gelnet's (u = rate y)
        self.active = None  # (shear, thermostat) of the issued stage commands
        self.base = 0

    # -------------------------------------------------------------- LAMMPS instance
    def open(self):
        self.lmp = _new_lammps(log=self.out / LAMMPS_LOG)
        # only rank 0 reads pair_style table files: a local temporary directory serves every MPI layout
        self.table_dir = Path(tempfile.mkdtemp(prefix="gelnet-lammps-"))
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.size = int(self.lmp.extract_setting("world_size"))

    def start_fresh(self):
        self.place()
        box = Box(self.box[0], self.box[1], self.box[2], self.box[3])
        _start(self.lmp, self.scene, box, neighbor=self.neighbor)
        _create_atoms(self.lmp, box, self.pos, self.sysd["typ"], self.vel)
        _cmd(self.lmp, "timestep " + repr(self.dt))

    def start_from_restart(self, restart: Path):
        pre, post = LS.setup_commands(_type_masses(self.scene), neighbor=self.neighbor)
        _cmd(self.lmp, [c for c in pre if not c.startswith("boundary")])
        _cmd(self.lmp, f"read_restart {restart}")
        _cmd(self.lmp, [c for c in post if not c.startswith("mass")])
        _cmd(self.lmp, ["comm_modify vel yes", "timestep " + repr(self.dt)])

    # -------------------------------------------------------------- stages
    def issue_stage(self, *, add_profile: bool):
        st = self.stages[self.stage_index]
        lmp = self.lmp
        if self.active is not None:
            _cmd(lmp, LS.stage_unfix_commands(*self.active))
        shear = st.rate != 0
        _issue_pairs(lmp, self.scene, st, table_dir=self.table_dir, rank=self.rank, contact=self.contact,
                     seed=_seed(self.seed, 1, self.stage_index, self.step), drop_lubrication=self.drop_lubrication)
        _cmd(lmp, LS.stage_fix_commands(self.scene, st, seed=_seed(self.seed, 2, self.stage_index, self.step),
                                        shear=shear))
        self.active = (shear, LS.langevin_damping(self.scene, st) is not None)
        if add_profile and st.rate != self.profile_rate:
            lo, hi = self._box_lohi()
            dr = st.rate - self.profile_rate
            # LAMMPS's streaming profile (compute temp/deform) is rate (y - ylo): add that one
            _cmd(lmp, f"velocity all ramp vx 0.0 {dr * (hi[1] - lo[1])!r} y {lo[1]!r} {hi[1]!r} sum yes units box")
            self.profile_rate = st.rate
        self.state[1] = st.rate
        self.base = self.step
        self.first_chunk = True

    def _box_lohi(self):
        lo, hi, *_ = self.lmp.extract_box()
        return lo, hi

    def advance(self, nsteps):
        end = sum(s.n_steps for s in self.stages[: self.stage_index + 1])
        pre = "yes" if self.first_chunk else "no"
        _cmd(self.lmp, f"run {int(nsteps)} start {self.base} stop {end} pre {pre} post no")
        self.first_chunk = False
        Ly = self._box_lohi()[1][1] - self._box_lohi()[0][1]
        self.frame_shift += 0.5 * self.profile_rate * Ly * nsteps * self.dt
        self.state[0] += self.state[1] * self.dt * nsteps
        self.step += nsteps
        if int(self.lmp.get_thermo("step")) != self.step:
            raise SimulationError(f"LAMMPS is at step {self.lmp.get_thermo('step')}, gelnet expected {self.step}.")
        self.read_state()

    def read_state(self):
        """Positions, velocities, images and box in gelnet's frame; the stage computes' pressure, T, energy."""
        lmp = self.lmp
        lo, hi, xy, yz, xz, _, _ = lmp.extract_box()
        Lx, Ly, Lz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
        x = _gather(lmp, "x", 1, 3)
        v = _gather(lmp, "v", 1, 3)
        img = _gather(lmp, "image", 0, 3)
        h = np.array([[Lx, xy, xz], [0.0, Ly, yz], [0.0, 0.0, Lz]])
        unwrapped = x + img @ h.T
        unwrapped[:, 0] -= self.frame_shift
        v[:, 0] -= 0.5 * self.profile_rate * Ly
        box = Box(Lx, Ly, Lz, xy / Ly, xz / Lz, yz / Lz)
        self.pos, self.image = box.wrap(unwrapped, return_images=True)
        self.vel = v
        self.box = np.array([Lx, Ly, Lz, xy / Ly])
        self.box_full = box
        self.T = float(lmp.numpy.extract_compute("tcur", 0, 0))
        self.P = np.asarray(lmp.numpy.extract_compute("pcur", 0, 1), dtype=np.float64)[_TO_HOOMD].copy()
        self.state[4] = float(lmp.numpy.extract_compute("pe", 0, 0))
        if not (np.all(np.isfinite(self.pos)) and np.isfinite(self.state[4])):
            raise SimulationError(f"The LAMMPS integration became unstable at step {self.step}.")

    # -------------------------------------------------------------- output (rank 0 writes)
    def pressure_tensor(self):
        return self.P.copy(), self.T

    def frame_box(self):
        b = self.box_full
        return [b.Lx, b.Ly, b.Lz, b.xy, b.xz, b.yz]

    def write_frame(self):
        if self.rank == 0:
            super().write_frame()
        else:
            self.last_frame_step = self.step

    def write_log(self):
        if self.rank == 0:
            super().write_log()
        else:
            self.last_log_step = self.step

    def checkpoint(self):
        name = f"lammps-{self.step}.restart"
        if self.rank == 0:
            self.gsd.flush()
            self.log.flush()
        _cmd(self.lmp, f"write_restart {self.out / name}")
        # write_restart re-initialises LAMMPS (fix deform takes the current tilt as its start): the next run
        # must start its fix deform bookkeeping here, with a set-up run
        self.base = self.step
        self.first_chunk = True
        if self.rank != 0:
            return
        d = {"version": _CHECKPOINT_VERSION, "run_id": self.scene.run_id, "restart": name, "step": self.step,
             "stage_index": self.stage_index, "n_frames": self.n_frames, "n_logs": self.n_logs,
             "last_frame_step": self.last_frame_step, "last_log_step": self.last_log_step,
             "strain": float(self.state[0]), "rate": float(self.state[1]), "profile_rate": self.profile_rate,
             "frame_shift": self.frame_shift}
        write_text_atomic(self.out / LAMMPS_CHECKPOINT, json.dumps(d, indent=1))
        for p in self.out.glob("lammps-*.restart"):
            if p.name != name:
                p.unlink()

    def restore(self):
        d = json.loads((self.out / LAMMPS_CHECKPOINT).read_text())
        if d["run_id"] != self.scene.run_id:
            raise SimulationError(f"The checkpoint in {self.out} belongs to run {d['run_id']}, not {self.scene.run_id}.")
        self.step, self.stage_index = int(d["step"]), int(d["stage_index"])
        self.n_frames, self.n_logs = int(d["n_frames"]), int(d["n_logs"])
        self.last_frame_step, self.last_log_step = int(d["last_frame_step"]), int(d["last_log_step"])
        self.state[0], self.state[1] = d["strain"], d["rate"]
        self.profile_rate, self.frame_shift = float(d["profile_rate"]), float(d["frame_shift"])
        if self.rank == 0:
            truncate_gsd(self.out / self.scene.output.gsd, self.n_frames)
            truncate_gsd(self.out / self.scene.output.log, self.n_logs)
        return self.out / d["restart"]

    # -------------------------------------------------------------- main loop
    def enter_stage(self):
        self.issue_stage(add_profile=True)
        if self.step == 0:
            self.advance(0)
            self.write_frame()
            self.write_log()
            self.checkpoint()

    def loop(self, *, entered: bool):
        progress = self.progress
        self.progress = progress and self.rank == 0     # one progress line per run, not per rank
        try:
            return super().loop(entered=entered)
        finally:
            self.progress = progress


def _status(out: Path, scene: Scene, status: str, step: int, *, np_: int, wall=None, nsteps=None, n=None):
    timing = None
    if wall is not None:
        timing = {"steps_this_run": int(nsteps), "particle_steps_per_second": n * nsteps / max(wall, 1e-12)}
    write_status(out, scene, status, step, wall=wall, engine={"engine": "lammps", "np": np_}, timing=timing)


def _open_run(r: LammpsRun, scene: Scene, out: Path, resume: bool) -> tuple[bool, bool]:
    """Start LAMMPS fresh or from the last restart; returns (resumed, entered: resumed inside a stage)."""
    if begin(out, scene, resume, out / LAMMPS_CHECKPOINT):
        r.open()
        restart = r.restore()
        r.start_from_restart(restart)
        stage_start = sum(s.n_steps for s in r.stages[: r.stage_index])
        entered = r.stage_index < len(r.stages) and r.step > stage_start
        if entered:
            r.issue_stage(add_profile=False)
            r.advance(0)
        if r.rank == 0:
            r.gsd = open_gsd(out / scene.output.gsd, "a")
            r.log = open_gsd(out / scene.output.log, "a")
        return True, entered
    r.open()
    if r.rank == 0:
        scene.write(out / SCENE_FILE)
        r.gsd = open_gsd(out / scene.output.gsd, "w")
        r.log = open_gsd(out / scene.output.log, "w")
    r.start_fresh()
    return False, False


def _run_here(scene: Scene, out: Path, *, resume: bool, progress: bool, drop_lubrication: bool,
              neighbor: str) -> SimulationResult:
    """Run in this process (one rank of an MPI job, or the serial engine)."""
    # validate the translation before touching the directory
    for st in stages(scene):
        LS.pair_terms(scene, st, drop_lubrication=drop_lubrication)
    r = LammpsRun(scene, out, progress=progress, drop_lubrication=drop_lubrication, neighbor=neighbor)
    resumed, entered = _open_run(r, scene, out, resume)
    if r.rank == 0:
        _status(out, scene, "running", r.step, np_=r.size)
    try:
        wall, nsteps = r.loop(entered=entered)
    finally:
        if r.rank == 0:
            r.log.close()
            r.gsd.close()
        r.lmp.close()
        shutil.rmtree(r.table_dir, ignore_errors=True)
    if r.rank == 0:
        _status(out, scene, "complete", r.step, np_=r.size, wall=wall, nsteps=nsteps, n=r.n)
    return r.result(wall=wall, steps_run=nsteps, resumed=resumed)


def _run_mpi(scene: Scene, out: Path, *, resume: bool, progress: bool, np_: int, drop_lubrication: bool,
             neighbor: str, timeout) -> SimulationResult:
    """``mpiexec -np N python -m gelnet.sim.engines.lammps ...`` with the wheel's MPI; the ranks write ``out``."""
    _lammps_module()  # a clear error here rather than in N ranks
    launcher = mpiexec()
    if launcher is None:
        raise MissingDependencyError(f"np > 1 needs an MPI launcher (mpiexec): {_PIP}.")
    if not resume:
        check_fresh_out(out, scene, out / LAMMPS_CHECKPOINT)
    spec = out / ".launch-scene.toml"
    spec.write_text(scene.to_toml())
    cmd = [launcher, "-np", str(np_), sys.executable, "-m", "gelnet.sim.engines.lammps", "--scene", str(spec),
           "--name", scene.name, "--out", str(out), "--neighbor", neighbor]
    cmd += ["--resume"] * resume + ["--progress"] * progress + ["--drop-lubrication"] * drop_lubrication
    env = dict(os.environ)
    lib = mpi_library()
    if lib:
        env["LD_LIBRARY_PATH"] = os.path.dirname(lib) + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    env.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    spec.unlink(missing_ok=True)
    if proc.returncode != 0:
        raise SimulationError(f"The MPI LAMMPS run ({' '.join(cmd)}) failed with exit status {proc.returncode}:\n"
                              f"{proc.stderr[-3000:]}")
    if progress and proc.stderr:
        sys.stderr.write(proc.stderr)
    status = json.loads((out / STATUS_FILE).read_text())
    sysd = build_system(scene)
    n = len(sysd["typ"])
    return SimulationResult(
        run_id=scene.run_id, directory=out, trajectory=out / scene.output.gsd, log=out / scene.output.log,
        scene_file=out / SCENE_FILE, n_particles=n, n_colloids=sysd["n_colloids"], n_steps=int(status["step"]),
        wall_time=float(status.get("wall_time_s", wall)),
        particle_steps_per_second=float(status.get("particle_steps_per_second", 0.0)), resumed=resume,
    )


class LammpsEngine(Engine):
    """The LAMMPS engine (the ``lammps`` wheel; ``np > 1`` through MPI)."""

    name = "lammps"
    checkpoint = LAMMPS_CHECKPOINT
    options = ("np", "drop_lubrication", "neighbor", "timeout")
    missing = "the 'lammps' package is not installed (pip install 'lammps[mpi]')"

    def require(self) -> None:
        require_module("lammps", "The LAMMPS engine needs the 'lammps' package", _PIP + ".")

    def prepare(self, scene: Scene, *, np: int = 1, drop_lubrication: bool = False, neighbor: str = "multi",
                timeout: float | None = None):
        np_ = check_int(np, "np", "run_lammps", low=1)
        if neighbor not in ("multi", "bin"):
            raise InvalidInputError(
                f"The 'neighbor' parameter of run_lammps must be 'multi' or 'bin'. Got {neighbor!r}.")
        for st in stages(scene):
            LS.pair_terms(scene, st, drop_lubrication=drop_lubrication)
            if st.rate and st.deformer == "boxshear":
                raise InvalidInputError(
                    f"Stage {st.name!r} asks for deformer 'boxshear' (the paper authors' HOOMD BoxShear: a tilting box "
                    "without Lees-Edwards velocity remap), which gelnet does not map onto LAMMPS (its fix deform "
                    "remaps velocities). Use engine='embedded' or 'hoomd', or deformer 'lees-edwards'.")
        stab = contact_stability(scene)
        if stab > 1.5:
            warnings.warn(f"protocol.dt = {scene.protocol.dt:g} puts the contact repulsion at omega dt = {stab:.2f}.",
                          GelnetWarning, stacklevel=4)
        return {"np_": np_, "drop_lubrication": drop_lubrication, "neighbor": neighbor, "timeout": timeout}

    def execute(self, scene: Scene, out: Path, setup, *, resume: bool, progress: bool):
        if setup["np_"] == 1:
            return _run_here(scene, out, resume=resume, progress=progress,
                             drop_lubrication=setup["drop_lubrication"], neighbor=setup["neighbor"])
        return _run_mpi(scene, out, resume=resume, progress=progress, **setup)

    def pair_forces_on(self, scene, stage, pos, typ, box, *, vel=None, **options):
        return pair_forces_on(scene, stage, pos, typ, box, vel=vel, **options)


def run_lammps(scene, *, out=None, resume: bool = False, progress: bool = False, np: int = 1,
               drop_lubrication: bool = False, neighbor: str = "multi",
               timeout: float | None = None) -> SimulationResult:
    """Run a scene's protocol with LAMMPS; same run directory and GSD schema as the embedded engine.

    Placement and initial velocities come from the embedded engine's seeded routine, so both engines start
    from the same configuration. Each stage re-issues the pair coefficients (rescaled ``dpd``, ``morse`` on h,
    ``lepton`` contact) and its fixes (``fix nve``; ``fix langevin`` with per-type damping m / (6 pi eta0 a)
    for the implicit fidelity; ``fix deform ... xy erate ... remap v flip yes`` under shear with compute
    ``temp/deform`` in the bath and the pressure).

    Parameters
    ----------
    scene : Scene, dict, shipped scene name or TOML path
    out : path or None
        Run directory (default ``runs/<name>-<run_id>``): scene.toml, trajectory.gsd, log.gsd, run.json,
        lammps.log, lammps-checkpoint.json and ``lammps-<step>.restart`` (LAMMPS ``write_restart``).
    resume : bool
        Continue from the last restart file; frames written after it are dropped. The continuation is
        statistically, not bitwise, the same trajectory (LAMMPS's thermostat RNG state is not in restarts).
    progress : bool
        Progress and ETA on stderr.
    np : int
        MPI ranks. 1 runs in this process; > 1 launches ``mpiexec -np N python -m gelnet.sim.engines.lammps``
        with the wheel's MPI and waits for it.
    drop_lubrication : bool
        Run a scene with ``interactions.lubrication = true`` as CM-DPD without squeeze lubrication (otherwise
        it raises: LAMMPS has no polydisperse lubrication).
    neighbor : {"multi", "bin"}
        LAMMPS neighbour-list style (multi: per-type cutoffs, faster with solvent beads; see docs/sim.md).
    timeout : float or None
        Seconds allowed for the MPI subprocess (np > 1).

    Returns
    -------
    SimulationResult
    """
    return LammpsEngine().run(scene, out=out, resume=resume, progress=progress, np=np,
                              drop_lubrication=drop_lubrication, neighbor=neighbor, timeout=timeout)


def _main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m gelnet.sim.engines.lammps",
                                description="One rank of a gelnet LAMMPS run.")
    p.add_argument("--scene", required=True)
    p.add_argument("--name", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--progress", action="store_true")
    p.add_argument("--drop-lubrication", action="store_true")
    p.add_argument("--neighbor", default="multi")
    a = p.parse_args(argv)
    scene = load_scene(a.scene)
    if a.name:
        scene = scene.replace(name=a.name)
    _run_here(scene, Path(a.out), resume=a.resume, progress=a.progress, drop_lubrication=a.drop_lubrication,
              neighbor=a.neighbor)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
