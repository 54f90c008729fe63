"""Benchmark of gelnet.sim: placement time and particle-steps per second of the embedded engine.

Usage: python benchmarks/bench_sim.py [--quick]

Prints a markdown table. Each engine row runs a gelation stage (implicit) or a DPD fluid (explicit)
through the public ``gelnet.sim.run`` with output every 10^5 steps, after a warm-up run that compiles
the numba kernels (compile time is not counted). The LAMMPS comparison of issue 7 needs the
``lammps`` engine, which is not implemented yet (docs/sim.md, "What is left").
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

import gelnet.sim as gs


def _scene(L, *, gelate, explicit=False, lubrication=False, shear=None):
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
        d["system"].update({"solvent": True, "phi": 0.0016 * 343 / L**3, "large_fraction": 0.0, "a_small": 0.5})
        d["interactions"]["dpd"] = True
    return gs.Scene.from_dict(d)


def _time_run(scene):
    with tempfile.TemporaryDirectory() as tmp:
        res = gs.run(scene, out=os.path.join(tmp, "r"))
    return res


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
        rows.append(("placement, bimodal phi = 0.2", f"L = {L:g}", len(radii), f"{time.perf_counter() - t0:.3f} s", ""))
    _time_run(_scene(16.0, gelate=0.05))  # compile
    _time_run(_scene(16.0, gelate=0.05, lubrication=True, shear=0.01))
    _time_run(_scene(7.0, gelate=0.01, explicit=True))
    t = 2.0 if quick else 10.0
    cases = [("implicit, Morse + contact (gelation)", 42.0, {})]
    if not quick:
        cases += [
            ("implicit, Morse + contact (gelation)", 30.0, {}),
            ("implicit, Morse + contact (gelation)", 60.0, {}),
            ("implicit + lubrication (gelation)", 42.0, {"lubrication": True}),
            ("implicit, shear at Mn = 5.9", 42.0, {"shear": 2.0}),
        ]
    for label, L, kw in cases:
        g = 0.5 if kw.get("shear") else t
        res = _time_run(_scene(L, gelate=g, **kw))
        rows.append((label, f"L = {L:g}", res.n_particles, f"{res.n_steps / res.wall_time:,.0f} steps/s",
                     f"{res.particle_steps_per_second / 1e6:.2f} M"))
    for L in ([7.0] if quick else [7.0, 10.0]):
        res = _time_run(_scene(L, gelate=0.5 if quick else 1.0, explicit=True))
        rows.append(("explicit CM-DPD fluid (1 colloid)", f"L = {L:g}", res.n_particles,
                     f"{res.n_steps / res.wall_time:,.0f} steps/s", f"{res.particle_steps_per_second / 1e6:.2f} M"))
    print("| case | size | particles | speed | particle-steps/s |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(x) for x in r) + " |")
    print("\nmachine: 2 cores (shared), no GPU; embedded engine single-threaded; LAMMPS engine not yet available")


if __name__ == "__main__":
    main()
