"""Reader/writer overhead: gelnet.io against the bare libraries it wraps.

    python benchmarks/bench_io.py [--quick]

Prints a markdown table of median wall times (ms) and the ratio gelnet / library.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np
import pandas as pd

import gelnet
import gelnet.io


def timed(fn, repeat):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out) * 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n, repeat = (16_000, 3) if args.quick else (100_000, 5)
    rng = np.random.default_rng(0)
    box = gelnet.Box(70, 70, 70, xy=0.3)
    frame = gelnet.Frame(box.cartesian(rng.random((n, 3)) - 0.5), np.where(rng.random(n) < 0.5, 1.0, 2.0), box,
                         typeid=rng.integers(0, 2, n), types=("S", "L"))
    import gsd.hoomd

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "f.gsd")
        t_write = timed(lambda: gelnet.io.write_gsd(path, frame), repeat)

        def raw_write():
            g = gsd.hoomd.Frame()
            g.configuration.box = frame.box.to_hoomd()
            g.particles.N = n
            g.particles.types = list(frame.types)
            g.particles.typeid = frame.typeid
            g.particles.position = frame.positions
            g.particles.diameter = 2 * frame.radii
            with gsd.hoomd.open(os.path.join(tmp, "raw.gsd"), "w", precision="double") as f:
                f.append(g)

        rows.append(("write_gsd (double)", t_write, timed(raw_write, repeat)))

        def raw_read():
            with gsd.hoomd.open(path, "r") as f:
                g = f[0]
                np.asarray(g.particles.position, dtype=np.float64)

        rows.append(("read_frame gsd", timed(lambda: gelnet.io.read_frame(path), repeat), timed(raw_read, repeat)))
        csv = os.path.join(tmp, "t.csv")
        pd.DataFrame({"x": frame.positions[:, 0], "y": frame.positions[:, 1], "z": frame.positions[:, 2],
                      "radius": frame.radii, "particle": np.arange(n)}).to_csv(csv, index=False)
        rows.append(("read_frame csv", timed(lambda: gelnet.io.read_frame(csv), repeat),
                     timed(lambda: pd.read_csv(csv), repeat)))
    print(f"N = {n} particles, median of {repeat}\n")
    print("| operation | gelnet (ms) | bare library (ms) | ratio |")
    print("|---|---|---|---|")
    for name, a, b in rows:
        print(f"| {name} | {a:.1f} | {b:.1f} | {a / b:.2f} |")


if __name__ == "__main__":
    main()
