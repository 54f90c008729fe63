"""Time D2min and bond survival over a sheared 16k-particle trajectory: serial, fresh process pool, warm FramePool.

System: a 16k-particle bimodal gel from ``benchmarks/gelgen.py`` (a_S = 1, a_L = 2,
phi = 0.2), sheared affinely in xy up to strain 2 (tilt flips included) with Gaussian
non-affine noise (sigma = 0.02 a_S per frame, accumulated), written to a GSD file
(float64) so that the process workers read the file themselves, as on real data.

Measured: ``d2min_series`` (cutoff 4.5: every SS/SL/LL contact shell) and
``bond_survival`` (reference contact network, delta = 0.05), each over all frames, with

- ``backend="serial"``;
- ``backend="processes", n_jobs=J``: a fresh pool for the call (its start-up included);
- ``backend=FramePool(J)``: warm workers, reused across calls (after one warm-up call);
- serial again after this process got the workers' malloc setting (``_tune_malloc``: freed
  memory stays in the heap), the fair baseline for the workers' per-frame CPU.

Besides wall-clock times it prints CPU seconds: the parent's, the workers' inside tasks
(from each task's ``time.process_time``) and the workers' start-up, so that the cost of
the pool can be judged on a machine shared with other jobs (there wall-clock speed-ups
are meaningless; the load average is printed). For the issue's target use
``--frames 1000`` on an otherwise idle 2-core machine.

Usage::

    python benchmarks/bench_yielding.py [--quick] [--frames 1000] [--n 16000] [--jobs 2] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

import gelnet  # noqa: E402
from gelnet.analysis import _backends as TA  # noqa: E402
from gelnet.yielding import FramePool, bond_survival, d2min_series  # noqa: E402


def make_trajectory(path, n, n_frames, seed=1):
    from gelgen import gel_frame

    rng = np.random.default_rng(seed)
    ref = gel_frame(n, seed=seed)
    box0 = ref.box
    gam = np.linspace(0.0, 2.0, n_frames)
    w = np.zeros((ref.n_particles, 3))
    frames = []
    for k, g in enumerate(gam):
        if k:
            w += rng.normal(0.0, 0.02, size=w.shape)
        F = np.eye(3)
        F[0, 1] = g
        R = ref.positions @ F.T + w
        xy = g - np.floor(g + 0.5)
        box = box0.sheared(xy)
        frames.append(gelnet.Frame(box.wrap(R), ref.radii, box, ids=ref.ids, strain=g, step=k, time=float(k)))
    gelnet.io.write_gsd(path, frames)
    return ref


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def run(fn, backend, n_jobs):
    """Wall seconds, parent CPU seconds, worker task CPU, worker start-up CPU, new workers."""
    TA.LAST_RUN.clear()
    t, c = time.perf_counter(), _cpu()
    fn(backend=backend, n_jobs=n_jobs)
    wall, cpu = time.perf_counter() - t, _cpu() - c
    st = dict(TA.LAST_RUN)
    return dict(wall=wall, parent=cpu, task=st.get("task_cpu", 0.0), boot=st.get("boot_cpu", 0.0),
                new=st.get("new_workers", 0), ctx=st.get("context_bytes", 0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="24 frames instead of 120")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--n", type=int, default=16000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="runs per case; the fastest is reported")
    args = ap.parse_args(argv)
    nf = args.frames or (24 if args.quick else 120)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "shear.gsd")
        t = time.perf_counter()
        ref = make_trajectory(path, args.n, nf)
        t_make = time.perf_counter() - t
        net = gelnet.topology.contact_network(ref, delta=0.05)
        # warm-up of this process (numba compile or cache load, imports)
        d2min_series(path, cutoff=4.5, frames=[0])
        bond_survival(path, frames=[0], network=net)
        analyses = (
            ("D2min", lambda **kw: d2min_series(path, cutoff=4.5, **kw)),
            ("bond survival", lambda **kw: bond_survival(path, network=net, **kw)),
        )
        # the first process-backend call of a Python process also starts the fork server (once per process)
        t_first = timed(lambda: d2min_series(path, cutoff=4.5, frames=[0, 1], backend="processes", n_jobs=args.jobs))
        t_again = timed(lambda: d2min_series(path, cutoff=4.5, frames=[0, 1], backend="processes", n_jobs=args.jobs))
        rows = []
        with FramePool(args.jobs) as pool:
            for name, fn in analyses:
                fn(backend=pool, frames=[0, 1])  # start the workers, load their kernels
                res = {}
                for label, backend in (("serial", "serial"), ("processes (fresh pool)", "processes"),
                                       ("FramePool (warm)", pool)):
                    runs = [run(fn, backend, args.jobs) for _ in range(args.repeat)]
                    res[label] = min(runs, key=lambda r: r["wall"])
                rows.append((name, res))
        # the workers keep freed memory in their heap (gelnet.analysis._backends._tune_malloc); the same setting
        # in this process gives the fair serial baseline (it changes this process for good, so it comes last)
        TA._tune_malloc()
        for name, fn in analyses:
            runs = [run(fn, "serial", args.jobs) for _ in range(args.repeat)]
            dict(rows)[name]["serial (malloc tuned)"] = min(runs, key=lambda r: r["wall"])
    load1 = os.getloadavg()
    print(f"# yielding benchmark: N = {ref.n_particles}, {net.n_bonds} bonds, {nf} frames "
          f"(trajectory written in {t_make:.1f} s), {os.cpu_count()} cores, n_jobs = {args.jobs}; "
          f"load average {load0[0]:.2f} before, {load1[0]:.2f} after\n")
    print("| analysis | backend | wall (s) | speed-up | parent CPU (s) | worker task CPU (s) | worker start-up CPU (s) "
          "| CPU per frame (ms) | 1,000 frames (s, extrapolated) |")
    print("|---|---|---|---|---|---|---|---|---|")
    tot = {}
    for name, res in rows:
        base = res["serial"]["wall"]
        for label, r in res.items():
            cpu_frame = (r["parent"] if label.startswith("serial") else r["task"]) / nf
            ext = r["wall"] * 1000 / nf
            tot[label] = tot.get(label, 0.0) + ext
            print(f"| {name} | {label} | {r['wall']:.2f} | {base / r['wall']:.2f} | {r['parent']:.2f} | "
                  f"{r['task']:.2f} | {r['boot']:.2f} | {1000 * cpu_frame:.2f} | {ext:.0f} |")
    for label, v in tot.items():
        print(f"| both | {label} | | {tot['serial'] / v:.2f} | | | | | {v:.0f} |")
    tuned = {name: res["serial (malloc tuned)"]["wall"] for name, res in rows}
    print("\nSpeed-up against the malloc-tuned serial run: " + ", ".join(
        f"{name}: fresh pool {tuned[name] / res['processes (fresh pool)']['wall']:.2f}, warm "
        f"{tuned[name] / res['FramePool (warm)']['wall']:.2f}" for name, res in rows))
    print(f"\nFirst process-backend call of this Python process (D2min, 2 frames): {t_first:.2f} s; the same call "
          f"again: {t_again:.2f} s (the difference starts the fork server and warms its numba kernel, once per process).")
    ctx = {name: res["FramePool (warm)"]["ctx"] for name, res in rows}
    print("Context pickled once per analysis: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in ctx.items()))
    print("'CPU per frame': serial = parent CPU / frames; pools = worker task CPU / frames (the pool's own per-frame "
          "cost is the excess over serial). '1,000 frames' scales the measured wall time linearly (start-up "
          "included once per call, so it overstates fresh pools at fewer frames).")


if __name__ == "__main__":
    main()
