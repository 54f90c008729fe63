"""``gelnet simulate``: run a scene from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import GelnetError, is_interrupt
from .engines import ENGINES, get_engine
from .engines.base import run
from .rundir import default_out
from .scene import Scene, list_scenes, load_scene

__all__ = ["main_simulate"]


def _engines_taking(option: str) -> list[str]:
    """The engines whose ``engine_options`` include ``option``."""
    return [e for e in ENGINES if option in get_engine(e).options]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gelnet simulate",
        description="Run a simulation scene (placement -> equilibration -> gelation -> [quench] -> [shear]) and write "
        "HOOMD-schema GSD output, a log, checkpoints and scene.toml into a run directory.",
    )
    p.add_argument("--scene", default="demo",
                   help=f"shipped scene name ({', '.join(list_scenes())}) or a path to a scene .toml (default: demo)")
    p.add_argument("--out", default=None, help="run directory (default: runs/<scene name>-<run id>)")
    p.add_argument("--engine", default=None, choices=ENGINES, help="override the scene's engine")
    p.add_argument("--seed", type=int, default=None, help="override protocol.seed (changes the run id)")
    p.add_argument("--quiet", action="store_true", help="no progress lines, only errors")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--np", type=int, default=None, metavar="N", help="lammps engine: MPI ranks (default 1)")
    p.add_argument("--drop-lubrication", action="store_true",
                   help="lammps engine: run a lubricated scene as CM-DPD without squeeze lubrication")
    p.add_argument("--device", default=None, choices=("auto", "cpu", "gpu"), help="hoomd engine: device")
    return p


def main_simulate(argv: list[str] | None = None) -> int:
    """Entry point of ``gelnet simulate``. Returns the process exit status.

    Loads the scene (``--scene``), applies ``--seed``/``--engine``, runs it with progress and ETA on
    stderr (unless ``--quiet``), then prints a summary of the last frame (colloids, mean coordination,
    percolation) and the output paths on stdout. Exit status 0 on success, 2 on a usage or scene
    error, 1 when the run fails, 130 on Ctrl-C (one line on stderr; the last checkpoint stays valid, so
    ``--resume`` continues the run).
    """
    args = _parser().parse_args(argv)
    try:
        scene = load_scene(args.scene)
        if args.seed is not None:
            scene = scene.replace(**{"protocol.seed": args.seed})
        if not args.quiet:
            s = scene.system
            print(f"[gelnet simulate] scene {scene.name!r} run {scene.run_id}: {s.n_small} small + {s.n_large} large "
                  f"colloids, L = {s.L:g}, phi = {s.phi:g}, fidelity {scene.fidelity}", file=sys.stderr, flush=True)
        engine = scene.engine if args.engine is None else args.engine
        opts = {}
        if args.np is not None:
            opts["np"] = args.np
        if args.drop_lubrication:
            opts["drop_lubrication"] = True
        if args.device is not None:
            opts["device"] = args.device
        wrong = [k for k in opts if k not in get_engine(engine).options]
        if wrong:
            print(f"gelnet simulate: error: --{wrong[0].replace('_', '-')} is an option of the "
                  f"{' / '.join(_engines_taking(wrong[0]))} engine, not of {engine!r}.", file=sys.stderr)
            return 2
        try:
            result = run(scene, engine=args.engine, out=args.out, resume=args.resume, progress=not args.quiet,
                         engine_options=opts or None)
        except (KeyboardInterrupt, SystemError) as exc:
            # a Ctrl-C that lands inside a numba kernel comes out as a SystemError chained to the KeyboardInterrupt
            if not _interrupted(exc):
                raise
            out = default_out(scene) if args.out is None else args.out
            has_ck = (Path(out) / get_engine(engine).checkpoint).is_file()
            again = list(sys.argv[2:] if argv is None else argv)
            if args.out is None:
                again += ["--out", str(out)]
            if "--resume" not in again:
                again.append("--resume")
            print("gelnet simulate: interrupted (Ctrl-C). "
                  + (f"The checkpoint in {out} is valid: continue with gelnet simulate {' '.join(again)}"
                     if has_ck else "No checkpoint was written yet; start again."),
                  file=sys.stderr)
            return 130
    except GelnetError as exc:
        print(f"gelnet simulate: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    if not args.quiet:
        summary = _summary(result)
        print(f"run {result.run_id}: {result.n_steps} steps in {result.wall_time:.1f} s "
              f"({result.particle_steps_per_second:.3g} particle-steps/s)")
        if summary is not None:
            print(f"last frame: {summary.n_particles} colloids, mean coordination {summary.mean_coordination:.2f}, "
                  f"largest cluster {100 * summary.largest_cluster_fraction:.1f} %, "
                  f"percolates: {'yes' if summary.percolates else 'no'} ({summary.percolation_dimension}-D)")
        print(f"trajectory: {result.trajectory}\nlog: {result.log}\nscene: {result.scene_file}")
    return 0


def _interrupted(exc) -> bool:
    """Whether ``exc`` is, or was caused by, a KeyboardInterrupt (:func:`gelnet.errors.is_interrupt`)."""
    return is_interrupt(exc)


def _summary(result):
    import gsd.hoomd
    import numpy as np

    from ..box import Box
    from ..frame import Frame
    from ._analysis import gel_summary

    scene = Scene.from_toml(result.scene_file)
    with gsd.hoomd.open(str(result.trajectory), "r") as t:
        f = t[-1]
    keep = np.isin(np.asarray(f.particles.types)[f.particles.typeid], ["S", "L"])
    frame = Frame(f.particles.position[keep].astype(np.float64), f.particles.diameter[keep] / 2.0,
                  Box(*f.configuration.box[:4]))
    kappa = float(np.ravel(f.log.get("gelnet/kappa", [scene.interactions.kappa]))[0])
    return gel_summary(frame, delta=3.0 / kappa)
