"""Time D2min and bond survival over a sheared 16k-particle trajectory, serial vs processes.

System: a 16k-particle bimodal gel from ``benchmarks/gelgen.py`` (a_S = 1, a_L = 2,
phi = 0.2), sheared affinely in xy up to strain 2 (tilt flips included) with Gaussian
non-affine noise (sigma = 0.02 a_S per frame, accumulated), written to a GSD file
(float64) so that the process workers read the file themselves, as on real data.

Measured: ``d2min_series`` (cutoff 4.5: every SS/SL/LL contact shell) and
``bond_survival`` (reference contact network, delta = 0.05), each over all frames,
with ``backend="serial"`` and ``backend="processes", n_jobs=2``. Time per frame is
extrapolated linearly to 1,000 frames (the work is per frame; the fixed cost -- the
reference network and neighbour list, the process start-up -- is measured separately
as the time at 0 frames and added once).

Usage::

    python benchmarks/bench_yielding.py [--quick] [--frames 120] [--n 16000]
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
from gelnet.yielding import bond_survival, d2min_series  # noqa: E402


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


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="24 frames instead of 120")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--n", type=int, default=16000)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    nf = args.frames or (24 if args.quick else 120)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "shear.gsd")
        t = time.perf_counter()
        ref = make_trajectory(path, args.n, nf)
        t_make = time.perf_counter() - t
        net = gelnet.topology.contact_network(ref, delta=0.05)
        # warm-up (numba compile, imports)
        d2min_series(path, cutoff=4.5, frames=[0])
        bond_survival(path, frames=[0], network=net)
        rows = []
        for name, fn in (
            ("D2min", lambda **kw: d2min_series(path, cutoff=4.5, **kw)),
            ("bond survival", lambda **kw: bond_survival(path, network=net, **kw)),
        ):
            res = {}
            for backend, extra in (("serial", {}), ("processes", {"n_jobs": args.jobs})):
                t_one = timed(lambda: fn(frames=[0], backend=backend, **extra))
                t_all = timed(lambda: fn(backend=backend, **extra))
                per = max(t_all - t_one, 0.0) / max(nf - 1, 1)
                res[backend] = (t_all, t_one, per, t_one + 1000 * per)
            rows.append((name, res))
    print(f"# yielding benchmark: N = {ref.n_particles}, {net.n_bonds} bonds, {nf} frames "
          f"(trajectory written in {t_make:.1f} s), {os.cpu_count()} cores, n_jobs = {args.jobs}\n")
    print("| analysis | backend | total (s) | fixed (s) | per frame (ms) | extrapolated 1,000 frames (s) | speed-up |")
    print("|---|---|---|---|---|---|---|")
    tot = {"serial": 0.0, "processes": 0.0}
    for name, res in rows:
        for backend in ("serial", "processes"):
            t_all, t_one, per, ext = res[backend]
            tot[backend] += ext
            sp = res["serial"][3] / ext if backend == "processes" else 1.0
            print(f"| {name} | {backend} | {t_all:.2f} | {t_one:.2f} | {1000 * per:.1f} | {ext:.0f} | {sp:.2f} |")
    print(f"| both | serial | | | | {tot['serial']:.0f} | 1.00 |")
    print(f"| both | processes | | | | {tot['processes']:.0f} | {tot['serial'] / tot['processes']:.2f} |")


if __name__ == "__main__":
    main()
