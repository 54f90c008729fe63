"""Benchmark of gelnet.sim: placement time and particle-steps per second of the embedded engine.

Usage: python benchmarks/bench_sim.py [--quick]

Prints a markdown table. Each engine row runs a gelation stage (implicit) or a DPD fluid (explicit)
through the public ``gelnet.sim.run`` with output every 10^5 steps, after a warm-up run that compiles
the numba kernels (compile time is not counted); the thread rows time the engine's stepping on 1 and 2
numba threads (best of a few segments: the machine may be shared). The LAMMPS comparison of issue 7 is
benchmarks/bench_engines.py.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import gelnet.sim as gs


def _scene(L, *, gelate, explicit=False, lubrication=False, shear=None, bimodal_explicit=False):
    d = {
        "name": "bench",
        "system": {"L": L},
        "interactions": {"lubrication": lubrication},
        "protocol": {"seed": 1, "equilibrate": 0.0, "gelate": gelate},
        "output": {"frame_period": 100000, "log_period": 100000, "checkpoint_period": 1000000},
    }
    if shear:
        d["protocol"]["shear"] = {"strain": shear, "mason": 5.9}
    if explicit:
        d["fidelity"] = "explicit"
        d["system"]["solvent"] = True
        if not bimodal_explicit:
            d["system"].update({"phi": 0.0016 * 343 / L**3, "large_fraction": 0.0, "a_small": 0.5})
        d["interactions"]["dpd"] = True
    return gs.Scene.from_dict(d)


def _time_run(scene):
    with tempfile.TemporaryDirectory() as tmp:
        res = gs.run(scene, out=os.path.join(tmp, "r"))
    return res


def _best_segment(scene, steps, repeats, threads):
    """Best of ``repeats`` timed segments of ``steps`` steps of the gelation stage on ``threads`` numba threads.

    The machine is shared: the best segment is the one least disturbed by other jobs. The engine's
    small-system rule (one thread below PARALLEL_MIN_PARTICLES) and its adaptive thread choice are
    switched off so that the row shows the thread count it names.
    """
    import numba

    from gelnet.sim.engines import embedded as E

    old = E.PARALLEL_MIN_PARTICLES, E.ADAPTIVE_THREADS
    k = numba.get_num_threads()
    E.PARALLEL_MIN_PARTICLES, E.ADAPTIVE_THREADS = 0, False
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            r = E.EmbeddedRun(scene, Path(tmp), progress=False)
            r.place()
            r.stage_index = 1
            r.enter_stage()
            r.advance(max(20, steps // 5))  # compile, settle
            best = np.inf
            for _ in range(repeats):
                t0 = time.perf_counter()
                r.advance(steps)
                best = min(best, time.perf_counter() - t0)
            return r.n, best, r.state[3]
    finally:
        E.PARALLEL_MIN_PARTICLES, E.ADAPTIVE_THREADS = old
        numba.set_num_threads(k)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    quick = args.quick
    rows = []
    # placement
    for L in ([42.0] if quick else [42.0, 70.0]):
        sy = gs.System(L=L)
        radii = np.r_[np.full(sy.n_small, 1.0), np.full(sy.n_large, 2.0)]
        gs.random_placement(20.0, radii[:10], seed=0)
        t0 = time.perf_counter()
        gs.random_placement(L, radii, min_gap=0.002, seed=1)
        rows.append(("placement, bimodal phi = 0.2", f"L = {L:g}", len(radii), "", f"{time.perf_counter() - t0:.3f} s",
                     ""))
    _time_run(_scene(16.0, gelate=0.05))  # compile
    _time_run(_scene(16.0, gelate=0.05, lubrication=True, shear=0.01))
    _time_run(_scene(7.0, gelate=0.01, explicit=True))
    # threads: best-of segments through the engine's own stepping (the CM-DPD comparison of issue 7)
    reps = 3 if quick else 5
    seg = [("implicit demo system, Morse + contact (gelation)", _scene(42.0, gelate=1.0), 1000 if quick else 2000),
           ("explicit CM-DPD, bimodal phi = 0.2, rho = 3, no lubrication", _scene(16.0, gelate=1.0, explicit=True,
                                                                                 bimodal_explicit=True),
            100 if quick else 300)]
    if not quick:
        seg.append(("explicit CM-DPD, bimodal phi = 0.2, rho = 3, no lubrication",
                    _scene(20.0, gelate=1.0, explicit=True, bimodal_explicit=True), 200))
    for label, sc, steps in seg:
        for th in (1, 2):
            n, wall, _ = _best_segment(sc, steps, reps, th)
            rows.append((label, f"L = {sc.system.L:g}", n, th, f"{steps / wall:,.0f} steps/s",
                         f"{n * steps / wall / 1e6:.2f} M"))
    # whole runs through gs.run (numba's default threads, the engine's small-system rule on)
    t = 2.0 if quick else 10.0
    cases = [] if quick else [
        ("run(): implicit, Morse + contact (gelation)", 30.0, {}),
        ("run(): implicit, Morse + contact (gelation)", 60.0, {}),
        ("run(): implicit + lubrication (gelation)", 42.0, {"lubrication": True}),
        ("run(): implicit, shear at Mn = 5.9", 42.0, {"shear": 2.0}),
    ]
    for label, L, kw in cases:
        g = 0.5 if kw.get("shear") else t
        res = _time_run(_scene(L, gelate=g, **kw))
        rows.append((label, f"L = {L:g}", res.n_particles, "auto", f"{res.n_steps / res.wall_time:,.0f} steps/s",
                     f"{res.particle_steps_per_second / 1e6:.2f} M"))
    for L in ([7.0] if quick else [7.0, 10.0]):
        res = _time_run(_scene(L, gelate=0.5 if quick else 1.0, explicit=True))
        rows.append(("run(): explicit CM-DPD fluid (1 colloid)", f"L = {L:g}", res.n_particles, "auto",
                     f"{res.n_steps / res.wall_time:,.0f} steps/s", f"{res.particle_steps_per_second / 1e6:.2f} M"))
    print("| case | size | particles | threads | speed | particle-steps/s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(x) for x in r) + " |")
    load = os.getloadavg()
    print(f"\nmachine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"thread rows are the best of {reps} segments; 'auto' = numba's default threads with the engine's small-system rule "
          "(one thread below gelnet.sim.engines.embedded.PARALLEL_MIN_PARTICLES). LAMMPS: benchmarks/bench_engines.py")


if __name__ == "__main__":
    main()
