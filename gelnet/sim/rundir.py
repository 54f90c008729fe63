"""The run directory every engine writes: its file names, status file, GSD schema and the start/resume checks.

A run directory holds ``scene.toml`` (the scene, written first), ``trajectory.gsd`` and ``log.gsd`` (HOOMD
schema, written by gelnet for every engine: :func:`gsd_frame`, :func:`log_entries`), ``run.json`` (the status,
rewritten atomically: :func:`write_status`) and the engine's checkpoint files (named by each engine).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import GelnetError
from .scene import Scene

__all__ = ["SimulationError", "SimulationResult", "SCENE_FILE", "STATUS_FILE", "default_out", "write_text_atomic",
           "write_status", "check_same_run", "check_fresh_out", "open_gsd", "truncate_gsd", "truncate_after",
           "log_entries", "gsd_frame", "result", "finished_run"]

SCENE_FILE = "scene.toml"
STATUS_FILE = "run.json"


class SimulationError(GelnetError, RuntimeError):
    """A run cannot start or continue (existing output, mismatched checkpoint, unstable integration)."""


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


def result(scene: Scene, out: Path, *, n_particles: int, n_colloids: int, n_steps: int, wall: float,
           steps_run: int, resumed: bool) -> SimulationResult:
    """The :class:`SimulationResult` of a run in ``out`` (``steps_run``: steps of this invocation)."""
    return SimulationResult(
        run_id=scene.run_id, directory=out, trajectory=out / scene.output.gsd, log=out / scene.output.log,
        scene_file=out / SCENE_FILE, n_particles=n_particles, n_colloids=n_colloids, n_steps=n_steps,
        wall_time=wall, particle_steps_per_second=n_particles * steps_run / max(wall, 1e-12), resumed=resumed,
    )


def finished_run(out: Path, scene: Scene, total_steps: int) -> SimulationResult | None:
    """The result of ``scene``'s run in ``out`` when it is complete (run.json says so for this run id, at
    ``total_steps``, and the trajectory exists), else None. Read only: resuming a finished run touches no file, so
    the trajectory's identity (path, size, mtime: the analysis cache key) and the recorded wall time stay."""
    status, traj = out / STATUS_FILE, out / scene.output.gsd
    if not status.is_file() or not traj.is_file():
        return None
    try:
        d = json.loads(status.read_text())
    except (OSError, ValueError):
        return None
    if d.get("run_id") != scene.run_id or d.get("status") != "complete" or int(d.get("step", -1)) != total_steps:
        return None
    import gsd.hoomd

    with gsd.hoomd.open(str(traj), "r") as t:
        n = int(t[0].particles.N) if len(t) else 0
    return result(scene, out, n_particles=n, n_colloids=scene.system.n_colloids, n_steps=total_steps,
                  wall=float(d.get("wall_time_s", 0.0)), steps_run=0, resumed=True)


def default_out(scene: Scene) -> Path:
    """``runs/<name>-<run_id>``: the run directory when none is given."""
    return Path("runs") / f"{scene.name}-{scene.run_id}"


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and move it into place: a kill leaves the old or the
    new file, never half of one (no fsync: it guards against power loss, not kills)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_status(out: Path, scene: Scene, status: str, step: int, *, wall: float | None = None,
                 engine: dict | None = None, timing: dict | None = None) -> None:
    """Rewrite ``run.json``: run id, name, [``engine`` fields], status, step, [wall time, ``timing`` fields]."""
    d = {"run_id": scene.run_id, "name": scene.name, **(engine or {}), "status": status, "step": int(step)}
    if wall is not None:
        d["wall_time_s"] = round(wall, 3)
        d.update(timing or {})
    write_text_atomic(out / STATUS_FILE, json.dumps(d, indent=1))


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


# ---------------------------------------------------------------------- GSD files
def open_gsd(path, mode):
    import gsd.hoomd

    return gsd.hoomd.open(str(path), mode)


def _rewrite_gsd(path: Path, keep) -> None:
    """Keep the frames ``keep(src)`` (indices) of a GSD file, atomically."""
    import gsd.hoomd

    with gsd.hoomd.open(str(path), "r") as src:
        idx = keep(src)
        if idx is None:
            return
        tmp = path.with_name(path.name + ".tmp")
        with gsd.hoomd.open(str(tmp), "w") as dst:
            for k in idx:
                dst.append(src[k])
    os.replace(tmp, path)


def truncate_gsd(path: Path, n: int) -> None:
    """Keep the first ``n`` frames of a GSD file (atomically); frames written after a checkpoint go."""
    if not path.exists():
        if n:
            raise SimulationError(f"{path} is missing but the checkpoint records {n} frames in it.")
        return

    def keep(src):
        if len(src) == n:
            return None
        if len(src) < n:
            raise SimulationError(f"{path} holds {len(src)} frames but the checkpoint records {n}; it was damaged.")
        return range(n)

    _rewrite_gsd(path, keep)


def truncate_after(path: Path, step: int) -> None:
    """Drop frames of a GSD file written after ``step`` (a resumed run rewrites them)."""
    if not path.exists():
        return

    def keep(src):
        idx = [k for k in range(len(src)) if int(src[k].configuration.step) <= step]
        return None if len(idx) == len(src) else idx

    _rewrite_gsd(path, keep)


def log_entries(*, P, T, potential_energy, strain, rate, stage, kappa, time, momentum) -> dict:
    """The log quantities of one frame (every engine's): HOOMD's ThermodynamicQuantities names and gelnet's."""
    return {
        "md/compute/ThermodynamicQuantities/pressure_tensor": P,
        "md/compute/ThermodynamicQuantities/pressure": np.array([(P[0] + P[3] + P[5]) / 3]),
        "md/compute/ThermodynamicQuantities/kinetic_temperature": np.array([T]),
        "md/compute/ThermodynamicQuantities/potential_energy": np.array([potential_energy]),
        "gelnet/strain": np.array([strain]),
        "gelnet/shear_rate": np.array([rate]),
        "gelnet/shear_stress": np.array([-P[1]]),
        "gelnet/stage": np.array([stage], dtype=np.int64),
        "gelnet/kappa": np.array([kappa]),
        "gelnet/time": np.array([time]),
        "gelnet/momentum": momentum,
    }


def gsd_frame(step: int, box, log: dict, *, sysd: dict | None = None, pos=None, vel=None, image=None):
    """A ``gsd.hoomd.Frame`` of the trajectory schema: the particles (``sysd``'s types, diameters 2a, masses;
    positions and velocities in single precision) when ``sysd`` is given, else a log-only frame."""
    import gsd.hoomd

    f = gsd.hoomd.Frame()
    f.configuration.step = step
    f.configuration.box = box
    if sysd is not None:
        f.particles.N = len(sysd["typ"])
        f.particles.types = list(sysd["types"])
        f.particles.typeid = sysd["typ"].astype(np.uint32)
        f.particles.diameter = (2 * sysd["radii"]).astype(np.float32)
        f.particles.mass = sysd["mass"].astype(np.float32)
        f.particles.position = pos.astype(np.float32)
        f.particles.velocity = vel.astype(np.float32)
        f.particles.image = image.astype(np.int32)
    f.log = log
    return f
