"""The paper's three systems, end to end: simulate, analyse (quiescent + yielding), and the findings table.

``gelnet.reproduce(out)`` (and ``gelnet reproduce --out DIR``) runs, for each system (small monomodal, bimodal, large
monomodal) and each simulation seed, the shipped scene ``paper-<system>-<scale>`` (gelation, then shear) with
:func:`gelnet.sim.run` (resumable: a rerun continues or reuses the finished run), then for each clustering seed
:func:`gelnet.analyze` with the last frame before the shear as the quiescent reference and the shear frames for
yielding (cached, so a rerun of the table takes seconds). It writes one analysis directory per (system, simulation
seed, clustering seed), ``findings.csv`` (:func:`gelnet.report.findings`, mean and spread over all seeds of a system)
and ``reproduction.json`` (what ran where); ``gelnet report DIR`` then shows the findings table and the figures of
the three systems side by side. docs/reproduction.md discusses the verdicts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._validation import check_choice, check_int
from .errors import InvalidInputError, OutputError

__all__ = ["SYSTEMS", "Reproduction", "reproduce", "estimate_cost"]

#: System label -> scene name pattern (``scale`` is "reduced" or "full").
SYSTEMS = {"small": "paper-small-{scale}", "bimodal": "paper-bimodal-{scale}", "large": "paper-large-{scale}"}

#: Measured embedded-engine throughput of one one-thread run on this project's 2-core machines, two runs side by
#: side (particle-steps/s, implicit solvent: 3.7 M for the reduced small and bimodal scenes, 4.7 M for the large one;
#: docs/reproduction.md), used only for the cost estimate printed before a run starts.
EMBEDDED_RATE = 4.0e6


@dataclass(frozen=True)
class Reproduction:
    """What :func:`reproduce` wrote.

    Attributes
    ----------
    out : pathlib.Path
    analyses : dict
        System -> list of analysis directories (every simulation x clustering seed).
    findings : pandas.DataFrame
        :func:`gelnet.report.findings` over those analyses.
    """

    out: Path
    analyses: dict
    findings: object


def _scene(system, scale, seed, overrides):
    from .sim import load_scene

    scene = load_scene(SYSTEMS[system].format(scale=scale)).replace(**{"protocol.seed": int(seed)})
    if overrides:
        scene = scene.replace(**overrides)
    return scene


def estimate_cost(scenes) -> dict:
    """Particles x steps of each scene and its wall time at :data:`EMBEDDED_RATE` (seconds, embedded engine)."""
    from .sim import stages

    out = {}
    for label, scene in scenes.items():
        sy = scene.system
        n = sy.n_colloids + (int(round(sy.rho * sy.volume * (1 - sy.phi))) if sy.solvent else 0)
        steps = sum(s.n_steps for s in stages(scene))
        out[label] = {"particles": n, "steps": steps, "seconds": n * steps / EMBEDDED_RATE}
    return out


def _makespan(seconds, jobs: int) -> float:
    """Wall time of tasks taken in the given order by ``jobs`` workers, each next task to the first free one
    (what the process pool does)."""
    free = [0.0] * max(1, jobs)
    for t in seconds:
        k = free.index(min(free))
        free[k] += t
    return max(free)


def _quiescent_frame(traj, scene) -> int:
    """Index of the last frame written before the shear stage starts."""
    from . import io
    from .sim import stages

    shear_start = sum(s.n_steps for s in stages(scene) if s.name != "shear")
    with io.open(traj) as t:
        steps = t.read_log()["step"].tolist()  # the step chunks only (GSD): no frame is read
    before = [k for k, s in enumerate(steps) if s <= shear_start]
    if not before or before[-1] == len(steps) - 1:
        raise InvalidInputError(f"The trajectory {traj} has no frames after the quiescent one: it was not sheared.")
    return before[-1]


def _simulate(scene_dict, engine, run_dir, progress, threads):
    """One simulation (in a worker of :func:`reproduce`'s process pool, or in-process): its trajectory path."""
    from . import sim
    from .lib.parallel import numba_threads

    scene = sim.Scene.from_dict(scene_dict)
    run_dir = Path(run_dir)
    with numba_threads(threads):
        res = sim.run(scene, engine=engine, out=run_dir, resume=(run_dir / "scene.toml").exists(), progress=progress)
    return str(res.trajectory)


def _study(scene_dict, engine, run_dir, progress, threads, cluster_seeds, cluster_options, cache):
    """One simulation, then its analyses (one per clustering seed): what :func:`reproduce` records of the run.

    A worker of the process pool runs the whole chain, so the analyses of a finished run overlap the simulations
    still running in the other workers."""
    from threadpoolctl import threadpool_limits

    from . import sim
    from .analysis import analyze
    from .lib.parallel import numba_threads

    traj = _simulate(scene_dict, engine, run_dir, progress, threads)
    q = _quiescent_frame(traj, sim.Scene.from_dict(scene_dict))
    adirs = []
    with numba_threads(threads), threadpool_limits(threads):
        for c in cluster_seeds:
            adir = Path(run_dir) / f"analysis-{c}"
            analyze(traj, reference=q, seed=int(c), cluster_options=cluster_options, cache=cache,
                    progress=progress).write(adir)
            adirs.append(str(adir))
    return {"trajectory": traj, "quiescent_frame": q, "analyses": adirs}


def _in_pool(calls, jobs, say):
    """Run ``calls`` = [(label, function, args)]; ``jobs`` > 1: in that many spawned worker processes, longest
    first as given. Returns {label: result}."""
    import time

    t0 = time.perf_counter()
    if jobs <= 1 or len(calls) == 1:
        out = {}
        for label, fn, args in calls:
            say(f"reproduce: {label}")
            out[label] = fn(*args)
            say(f"reproduce: {label} done ({time.perf_counter() - t0:.0f} s)")
        return out
    import concurrent.futures as cf
    import multiprocessing as mp

    from .sim.rundir import SimulationError

    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))
    try:
        futures = {pool.submit(fn, *args): label for label, fn, args in calls}
        for f in cf.as_completed(futures):
            try:
                f.result()
            except cf.process.BrokenProcessPool as e:
                raise SimulationError(
                    f"A worker process of reproduce died ({futures[f]}). Called from a script? The workers are "
                    "spawned and import the script again: put the call under `if __name__ == \"__main__\":`. "
                    "Otherwise the machine may be out of memory; jobs=1 (--jobs 1) runs everything in this "
                    "process, one at a time.") from e
            say(f"reproduce: {futures[f]} done ({time.perf_counter() - t0:.0f} s)")
    finally:
        # after Ctrl-C or a failed run the queued runs are dropped (a finished or interrupted one resumes on a rerun)
        pool.shutdown(wait=True, cancel_futures=True)
    return {label: f.result() for f, label in futures.items()}


def _threads(jobs):
    import os

    return max(1, (os.cpu_count() or 1) // jobs) if jobs > 1 else None


def _names(values, name, func) -> tuple:
    """A non-empty sequence of names (a bare string is one name, not its characters)."""
    if isinstance(values, str):
        values = (values,)
    try:
        out = tuple(values)
    except TypeError:
        raise InvalidInputError(f"The {name!r} parameter of {func} must be a sequence of names. Got {values!r}.") from None
    if not out:
        raise InvalidInputError(f"The {name!r} parameter of {func} is empty: name at least one.")
    return out


def _seeds(values, name, func) -> tuple:
    """A non-empty sequence of distinct ints >= 0 (1.5 and True are refused, not truncated)."""
    try:
        out = tuple(values)
    except TypeError:
        raise InvalidInputError(f"The {name!r} parameter of {func} must be a sequence of ints, e.g. (1, 2). "
                                f"Got {values!r}.") from None
    if not out:
        raise InvalidInputError(f"The {name!r} parameter of {func} is empty: give at least one seed.")
    for v in out:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidInputError(f"The {name!r} parameter of {func} must hold ints >= 0. Got {v!r} in {values!r}.")
    if len(set(int(v) for v in out)) != len(out):
        raise InvalidInputError(f"The {name!r} parameter of {func} repeats a seed: {values!r}.")
    return tuple(int(v) for v in out)


def reproduce(out, *, scale: str = "reduced", systems=("small", "bimodal", "large"), sim_seeds=(1, 2),
              cluster_seeds=(0, 1, 2), engine: str = "embedded", cluster_options: dict | None = None,
              scene_overrides: dict | None = None, jobs: int | None = None, progress: bool = False,
              say=print) -> Reproduction:
    """Run the paper's systems through gelation, shear, quiescent and yielding analysis; write the findings table.

    Parameters
    ----------
    out : path
        Output directory: ``<system>/sim-<seed>/`` (the run), ``<system>/sim-<seed>/analysis-<c>/`` (one per
        clustering seed), ``findings.csv``, ``reproduction.json``.
    scale : {"reduced", "full"}
        The shipped scenes: "reduced" (L = 35, implicit solvent: minutes to tens of minutes each on 2 cores) or "full"
        (L = 70, the paper's size, for HOOMD/LAMMPS/MPI users). The cost is printed before anything runs.
    systems : sequence of {"small", "bimodal", "large"}
    sim_seeds, cluster_seeds : sequences of int
    engine : str
        Simulation engine (:func:`gelnet.sim.run`).
    cluster_options : dict, optional
        Options of :func:`gelnet.topology.clusters` for the analyses. Default ``{"preset": "fast"}``: the
        paper's method at the paper's resolution (not gelnet's "calibrated" default, which makes fewer, larger
        clusters, docs/clusters.md) with lighter walks and embedding. Measured against the authors' settings
        ("paper"): the same k and bridge fraction within 10-15 % (demo gel k 93 vs 84, bridges 0.099 vs 0.094;
        reduced bimodal gel k 62 vs 55, 0.150 vs 0.135) and the findings' overlap and yielding rows within
        their seed spread, 4-10x faster (docs/reproduction.md). ``{"preset": "paper"}`` for the authors' own
        settings. The report says which preset made the bridges.
    scene_overrides : dict, optional
        ``Scene.replace`` changes applied to every scene (e.g. ``{"system.L": 14.0}`` for a tiny test run).
    jobs : int, optional
        Runs at the same time, each in its own spawned process with cpu_count // jobs threads (default: as many as
        there are cores, at most one per run). A worker simulates one (system, seed) and then analyses it, so the
        analyses of a finished run overlap the simulations still running. On 2 cores two one-thread runs side by
        side beat one two-thread run (a second thread gains the embedded engine 1.4-1.5x on these sizes,
        docs/performance.md). Results do not depend on it (every run is seeded, the engine is deterministic for
        any thread count, and each analysis is seeded). From a script, call it under
        ``if __name__ == "__main__":`` (spawned workers import the script again).
    progress : bool
        Progress bars of the simulations and analyses.
    say : callable
        Where the stage messages go (``print`` by default).

    Returns
    -------
    Reproduction
    """
    from .report import findings

    from .analysis.study import _check_cluster_options
    from .sim.engines import ENGINES

    func = "reproduce"
    check_choice(scale, "scale", func, ("reduced", "full"))
    check_choice(engine, "engine", func, tuple(ENGINES))
    cluster_options = _check_cluster_options({"preset": "fast"} if cluster_options is None else cluster_options, func)
    systems = _names(systems, "systems", func)
    bad = [s for s in systems if s not in SYSTEMS]
    if bad:
        raise InvalidInputError(f"Unknown system {bad[0]!r} for reproduce; known: {', '.join(SYSTEMS)}.")
    sim_seeds = _seeds(sim_seeds, "sim_seeds", func)
    cluster_seeds = _seeds(cluster_seeds, "cluster_seeds", func)
    if scene_overrides is not None and not isinstance(scene_overrides, dict):
        raise InvalidInputError(f"The 'scene_overrides' parameter of {func} must be a dict of \"section.key\" -> value. "
                                f"Got {type(scene_overrides).__name__} instead.")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"The output '{out}' of {func} is an existing file; give a directory as --out.")
    out.mkdir(parents=True, exist_ok=True)
    scenes = {(s, seed): _scene(s, scale, seed, scene_overrides) for s in systems for seed in sim_seeds}
    import os

    if jobs is None:
        jobs = min(len(scenes), os.cpu_count() or 1)
    jobs = min(check_int(jobs, "jobs", "reproduce", low=1), len(scenes))
    cost = estimate_cost({f"{s} seed {seed}": sc for (s, seed), sc in scenes.items()})
    total = sum(c["seconds"] for c in cost.values())
    wall = _makespan([c["seconds"] for c in cost.values()], jobs)
    parts = ", ".join(f"{k}: {v['particles']} particles x {v['steps']} steps" for k, v in cost.items())
    say(f"reproduce: {len(scenes)} simulations, about {total / 60:.0f} min of embedded-engine time, about "
        f"{wall / 60:.0f} min with {jobs} side by side, then the analyses ({parts})")
    analyses: dict[str, list[Path]] = {s: [] for s in systems}
    record = {"scale": scale, "engine": engine, "cluster_options": cluster_options, "systems": {}}
    if jobs > 1:
        say(f"reproduce: {len(scenes)} runs (simulation, then its analyses), {jobs} at a time "
            f"(worker processes, {_threads(jobs)} thread(s) each)")
    calls = [(f"{system}, simulation seed {seed}", _study,
              (scene.to_dict(), engine, str(out / system / f"sim-{seed}"), progress, _threads(jobs),
               [int(c) for c in cluster_seeds], cluster_options, str(out / "cache")))
             for (system, seed), scene in scenes.items()]
    done = _in_pool(calls, jobs, say)
    for (system, seed), (label, _, args) in zip(scenes, calls):
        analyses[system].extend(Path(p) for p in done[label]["analyses"])
        record["systems"].setdefault(system, []).append(
            {"seed": int(seed), "run": args[2], "quiescent_frame": done[label]["quiescent_frame"],
             "analyses": done[label]["analyses"]})
    table = findings({s: [str(p) for p in ps] for s, ps in analyses.items()}, cache=out / "cache")
    from ._atomic import write_table, write_text

    write_table(table, out / "findings.csv")
    write_text(out / "reproduction.json", json.dumps(record, indent=2))
    return Reproduction(out, analyses, table)
