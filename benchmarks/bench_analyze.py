"""Stage times of the whole quiescent analysis of one gel frame (gelnet.analyze's steps).

    python benchmarks/bench_analyze.py [--quick] [--n 16000] [--preset paper|fast]

Stages: contacts, tetrahedra (+ bipyramids), exact EBC, clusters (node2vec + UMAP + GMM/BIC +
validation), bridges, G_A (Born term) and G_NA (non-affine solve; timed as shear_modulus minus
the Born term). Then the same frame through gelnet.analyze twice, cold and from the cache.
Frame: benchmarks/gelgen.py (16k particles by default; --quick: 2k). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gelnet  # noqa: E402
from gelgen import gel_frame  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--preset", default="paper", choices=("paper", "fast"))
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    n = args.n or (2000 if args.quick else 16000)
    from gelnet import mechanics, topology

    frame = gel_frame(n, seed=args.seed)
    rows = []

    def stage(name, fn):
        t0 = time.perf_counter()
        out = fn()
        rows.append((name, time.perf_counter() - t0))
        print(f"  {name}: {rows[-1][1]:.2f} s", file=sys.stderr, flush=True)
        return out

    net = stage("contacts", lambda: topology.contact_network(frame, delta=0.05))
    stage("tetrahedra", lambda: topology.tetrahedra(net))
    stage("bipyramids", lambda: topology.bipyramids(net))
    stage("exact EBC", lambda: topology.edge_betweenness(net))
    cl = stage(f"clusters ({args.preset})", lambda: topology.clusters(net, seed=args.seed, preset=args.preset))
    stage("bridges", lambda: topology.bridges(net, cl.labels))
    pot = mechanics.Morse()
    stage("G_A", lambda: mechanics.born_modulus(frame, potential=pot, network=net))
    t0 = time.perf_counter()
    mechanics.shear_modulus(frame, potential=pot, network=net)
    total_mod = time.perf_counter() - t0
    rows.append(("G_NA (shear_modulus - G_A)", max(total_mod - rows[-1][1], 0.0)))
    whole = sum(t for _, t in rows)
    with tempfile.TemporaryDirectory() as d:
        opts = dict(seed=args.seed, cache=d, cluster_options={"preset": args.preset})
        t0 = time.perf_counter()
        gelnet.analyze(frame, **opts)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        gelnet.analyze(frame, **opts)
        warm = time.perf_counter() - t0
    print(f"\n{n} particles, {net.n_bonds} bonds, clusters k = {cl.k}; {os.cpu_count()} cores\n")
    print("| stage | seconds |\n|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.2f} |")
    print(f"| **sum of stages** | **{whole:.1f}** |")
    print(f"| gelnet.analyze, cold cache | {cold:.1f} |")
    print(f"| gelnet.analyze, from cache | {warm:.2f} |")


if __name__ == "__main__":
    main()
