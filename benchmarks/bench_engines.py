"""Embedded engine vs HOOMD-blue vs LAMMPS: particle-steps per second on the same CM-DPD scenes (no lubrication).

    python benchmarks/bench_engines.py [--quick] [--steps N] [--no-lammps] [--no-hoomd]

Scenes: the implicit bimodal gel scene (Langevin colloids, Morse + contact) and an explicit CM-DPD scene with DPD
solvent beads (reduced bimodal box, L = 15). Both engines start from the same placement (gelnet's
``random_placement``) in the gelation stage; each is warmed up (numba compiles, LAMMPS builds its lists) before
the timed steps. Embedded: numba threads 1 and 2 (``numba.set_num_threads``). LAMMPS: one process, and
``mpiexec -np 2`` (the wheel's MPI). HOOMD-blue: the installed build (the authors' vendored CPU wheel is serial:
one core), its ``DPDMorse`` path where it has one, else the stock path, same placement and stage, warmed up
(neighbour list, autotuning) before the timed ``Simulation.run``. Prints a markdown table with the ratios
embedded / HOOMD and embedded / LAMMPS at the embedded engine's core count.
The machine may be shared: the load average is printed with the table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path



def scenes(quick: bool):
    import gelnet.sim as gs

    implicit = gs.Scene.from_dict({
        "name": "bench-implicit", "system": {"L": 30.0 if quick else 42.0},
        "protocol": {"seed": 1, "equilibrate": 0.01, "gelate": 1.0},
    })
    explicit = gs.Scene.from_dict({
        "name": "bench-explicit", "fidelity": "explicit", "system": {"L": 15.0, "solvent": True},
        "interactions": {"dpd": True}, "protocol": {"seed": 1, "equilibrate": 0.01, "gelate": 1.0},
    })
    return [implicit, explicit]


def time_embedded(scene, steps: int, threads: int) -> tuple[int, float]:
    import numba

    from gelnet.sim.engines.embedded import EmbeddedRun

    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    r = EmbeddedRun(scene, Path(tempfile.mkdtemp()), progress=False)
    r.place()
    r.stage_index = 1
    r.enter_stage()
    r.advance(max(steps // 10, 20))  # warm-up (compiles on the first call)
    t = time.perf_counter()
    r.advance(steps)
    return r.n, time.perf_counter() - t


def time_hoomd(scene, steps: int, backend: str = "auto") -> tuple[int, float, str]:
    """HOOMD-blue on the CPU (one core for a serial build): (particles, wall seconds, backend used)."""
    import hoomd

    from gelnet.sim.engines import hoomd as H
    from gelnet.sim.engines.embedded import EmbeddedRun

    plan = H.hoomd_plan(scene, features=H.detect_features(hoomd), backend=backend)
    r = EmbeddedRun(scene, Path(tempfile.mkdtemp()), progress=False)
    r.place()
    names = [H.ENGINE_TYPES[int(t)] for t in r.sysd["typ"]]
    sim = hoomd.Simulation(device=hoomd.device.CPU(), seed=plan.seed)
    sim.create_state_from_snapshot(H._snapshot(hoomd, plan, r.pos, r.vel, names, r.box))
    st = plan.stages[1]
    integ = hoomd.md.Integrator(dt=plan.dt)
    integ.forces.extend(H._stage_forces(hoomd, plan, st, H._nlist(hoomd, plan), st.kT))
    integ.methods.append(H._method(hoomd, plan, st, st.kT))
    sim.operations.integrator = integ
    sim.run(max(steps // 10, 20))  # warm-up: neighbour list, autotuner
    t = time.perf_counter()
    sim.run(steps)
    return r.n, time.perf_counter() - t, plan.backend


def time_lammps_here(scene, steps: int, neighbor: str = "multi") -> tuple[int, float, int]:
    from gelnet.sim.engines.lammps import LammpsRun, _cmd

    out = Path(tempfile.mkdtemp())
    r = LammpsRun(scene, out, progress=False, drop_lubrication=False, neighbor=neighbor)
    r.open()
    try:
        r.start_fresh()
        r.stage_index = 1
        r.issue_stage(add_profile=True)
        _cmd(r.lmp, f"run {max(steps // 10, 20)} post no")  # warm-up: lists, tables
        t = time.perf_counter()
        _cmd(r.lmp, f"run {steps} pre no post no")
        wall = time.perf_counter() - t
        return r.n, wall, r.rank
    finally:
        r.lmp.close()
        shutil.rmtree(r.table_dir, ignore_errors=True)
        shutil.rmtree(out, ignore_errors=True)


def time_lammps_mpi(scene, steps: int, np_: int, neighbor: str) -> tuple[int, float]:
    from gelnet.sim.engines.lammps import mpi_library, mpiexec

    spec = Path(tempfile.mkdtemp()) / "scene.toml"
    spec.write_text(scene.to_toml())
    env = dict(os.environ, OMP_NUM_THREADS="1")
    lib = mpi_library()
    if lib:
        env["LD_LIBRARY_PATH"] = os.path.dirname(lib) + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    cmd = [mpiexec(), "-np", str(np_), sys.executable, __file__, "--worker", str(spec), "--steps", str(steps),
           "--neighbor", neighbor]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
    d = json.loads(line)
    return d["n"], d["wall"]


def _worker(spec: str, steps: int, neighbor: str) -> None:
    import gelnet.sim as gs

    n, wall, rank = time_lammps_here(gs.load_scene(spec), steps, neighbor)
    if rank == 0:
        print(json.dumps({"n": n, "wall": wall}), flush=True)


def main(argv=None) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--neighbor", default="multi")
    p.add_argument("--worker", default=None)
    p.add_argument("--no-lammps", action="store_true", help="skip LAMMPS")
    p.add_argument("--no-hoomd", action="store_true", help="skip HOOMD-blue")
    a = p.parse_args(argv)
    if a.worker:
        _worker(a.worker, a.steps, a.neighbor)
        return
    rows = []
    for sc in scenes(a.quick):
        explicit = sc.fidelity == "explicit"
        steps = a.steps or ((200 if explicit else 1000) if a.quick else (1000 if explicit else 5000))
        res = {}
        backend = "-"
        if not a.no_hoomd:
            n, w, backend = time_hoomd(sc, steps)
            res["hoomd"] = n * steps / w
        for cores in (1, 2):
            n, w = time_embedded(sc, steps, cores)
            res[("embedded", cores)] = n * steps / w
            if a.no_lammps:
                continue
            if cores == 1:
                n, w, _ = time_lammps_here(sc, steps, a.neighbor)
            else:
                n, w = time_lammps_mpi(sc, steps, cores, a.neighbor)
            res[("lammps", cores)] = n * steps / w
        for cores in (1, 2):
            e = res[("embedded", cores)]
            hd = res.get("hoomd", float("nan"))
            lm = res.get(("lammps", cores), float("nan"))
            rows.append((sc.name, n, steps, cores, e, hd, lm, e / hd, e / lm, backend))
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (cores: {os.cpu_count()}); "
          f"LAMMPS neighbor {a.neighbor}; HOOMD serial (1 core) at every row\n")
    print("| scene | particles | steps | embedded cores | embedded | HOOMD (1 core) | LAMMPS (same cores) "
          "| embedded / HOOMD | embedded / LAMMPS |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, n, steps, cores, e, hd, lm, rh, rl, backend in rows:
        print(f"| {name} | {n} | {steps} | {cores} | {e:.3g} | {hd:.3g} ({backend}) | {lm:.3g} | {rh:.2f} | {rl:.2f} |")


if __name__ == "__main__":
    main()
