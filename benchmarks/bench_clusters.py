"""Benchmark of gelnet.topology.clusters: walk generator, stage times, and stability (ARI) vs settings.

Usage::

    python benchmarks/bench_clusters.py [--quick] [--n 600] [--full 9213]

Prints markdown tables:

1. random walks: numba (first and second order) against the pure-Python reference;
2. settings vs time and stability on a gel-like network of ``--n`` particles
   (benchmarks/gelgen.py): for each setting, the mean time of two seeds, the adjusted
   Rand index (ARI) between the two seeds' labels and the ARI to the "paper" preset's
   labels (seed 0); k after validation;
3. (without --quick) the "fast" preset with bridges on a ``--full``-particle gel, per stage,
   for seeds 0 and 1, and the ARI between them;
4. (``--levers``) k-search settings on one full-scale embedding: time, fits, k, ARI.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import gelnet  # noqa: E402
from gelnet.topology import bridge_table, clusters, random_walks  # noqa: E402


def _ari(a, b):
    from sklearn.metrics import adjusted_rand_score

    m = (a >= 0) & (b >= 0)
    return adjusted_rand_score(a[m], b[m])


def _network(n, seed=1):
    try:
        from gelgen import gel_network

        return gel_network(n, seed=seed), "gelgen sticky-face aggregation (bimodal, phi = 0.2)"
    except ImportError:  # pragma: no cover - fallback generator: random geometric graph
        import networkx as nx

        g = nx.random_geometric_graph(n, (6.0 / n / (4 / 3 * np.pi)) ** (1 / 3), dim=3, seed=seed)
        e = np.array(g.edges())
        return gelnet.topology.ContactNetwork.from_edges(e[:, 0], e[:, 1], n_particles=n), "random geometric graph, z ~ 6"


def bench_walks(net, quick):
    rows = []
    nodes = np.flatnonzero(net.degree > 0)
    random_walks(net, walks_per_node=1, walk_length=3, seed=0)  # compile / load cache
    random_walks(net, walks_per_node=1, walk_length=3, p=0.5, q=2.0, seed=0)
    for label, p, q in (("first order (p = q = 1)", 1.0, 1.0), ("second order (p = 0.5, q = 2)", 0.5, 2.0)):
        t0 = time.perf_counter()
        w = random_walks(net, walks_per_node=20, walk_length=80, p=p, q=q, seed=0)
        t = time.perf_counter() - t0
        steps = w.size
        sub = nodes[: 100 if quick else 300]
        t0 = time.perf_counter()
        random_walks(net, walks_per_node=1, walk_length=80, p=p, q=q, nodes=sub, seed=0, method="python")
        tp = (time.perf_counter() - t0) / (len(sub) * 80) * steps
        rows.append((label, t, tp, tp / t, w.nbytes / 2**20))
    print(f"\n### Random walks, 20 x 80 from each of {len(nodes)} nodes\n")
    print("| walk | numba (s) | python (s, extrapolated) | speed-up | walks array (MiB) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.2f} | {r[2]:.0f} | {r[3]:.0f}x | {r[4]:.0f} |")


def bench_settings(net, quick):
    variants = [("paper (default)", dict(preset="paper")), ("fast", dict(preset="fast"))]
    base = dict(preset="fast")
    variants += [
        ("fast, walks_per_node 20", dict(base, walks_per_node=20)),
        ("fast, walk_length 80", dict(base, walk_length=80)),
        ("fast, dimensions 128", dict(base, dimensions=128)),
        ("fast, epochs 5", dict(base, epochs=5)),
        ("fast, umap_epochs 500", dict(base, umap_epochs=500)),
        ("fast, umap_epochs 50", dict(base, umap_epochs=50)),
        ("fast, k_search coarse-to-fine", dict(base, k_search="coarse-to-fine")),
        ("fast, k_search exhaustive", dict(base, k_search="exhaustive", k_max=min(net.n_particles // 3, 60))),
        ("fast, golden with k_max 60", dict(base, k_max=min(net.n_particles // 3, 60))),
    ]
    if quick:
        variants = variants[:2] + variants[-3:]
    seeds = (0, 1)
    ref = None
    rows = []
    for name, kw in variants:
        res = [clusters(net, seed=s, **kw) for s in seeds]
        if ref is None:
            ref = res[0].labels
        t = np.mean([r.timings["total"] for r in res])
        stages = {k: np.mean([r.timings[k] for r in res]) for k in ("walks", "word2vec", "umap", "gmm", "validation")}
        n_fits = np.mean([len(r.bic) for r in res])
        rows.append((name, t, stages, _ari(res[0].labels, res[1].labels), _ari(res[0].labels, ref),
                     "/".join(str(r.k_bic) for r in res), "/".join(str(r.k) for r in res), n_fits))
        print(f"  done {name}: {t:.1f} s", file=sys.stderr, flush=True)
    print(f"\n### Settings vs time and stability ({net.n_particles} particles, {net.n_bonds} bonds; 2 seeds each)\n")
    print("| setting | time (s) | walks | word2vec | umap | gmm (fits) | ARI seed 0 vs 1 | ARI vs paper seed 0 | k_bic | k |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, t, st, a01, aref, kb, k, nf in rows:
        print(f"| {name} | {t:.1f} | {st['walks']:.1f} | {st['word2vec']:.1f} | {st['umap']:.1f} | {st['gmm']:.1f} ({nf:.0f}) "
              f"| {a01:.2f} | {aref:.2f} | {kb} | {k} |")


def bench_full(n, seeds=(0, 1)):
    net, _ = _network(n)
    runs = []
    for seed in seeds:
        t0 = time.perf_counter()
        res = clusters(net, seed=seed, preset="fast")
        t1 = time.perf_counter()
        b = bridge_table(net, res)
        t2 = time.perf_counter()
        runs.append((res, b, t1 - t0, t2 - t1))
        print(f"  done full scale seed {seed}: {t2 - t0:.1f} s", file=sys.stderr, flush=True)
    print(f"\n### Full scale: preset 'fast' + bridges on {net.n_particles} particles ({net.n_bonds} bonds)\n")
    print("| stage | " + " | ".join(f"seed {s} (s)" for s in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for k in ("walks", "word2vec", "umap", "gmm", "validation"):
        print(f"| {k} | " + " | ".join(f"{r[0].timings[k]:.1f}" for r in runs) + " |")
    print("| bridges | " + " | ".join(f"{r[3]:.2f}" for r in runs) + " |")
    print("| **total** | " + " | ".join(f"**{r[2] + r[3]:.1f}**" for r in runs) + " |")
    print()
    for (res, b, _, _), seed in zip(runs, seeds):
        print(f"seed {seed}: k_bic = {res.k_bic} ({len(res.bic)} fits), k = {res.k}; bridges: {b.counts}, "
              f"fraction of cluster pairs singly connected = {b.fraction_single:.2f}")
    if len(runs) > 1:
        print(f"\nARI seed {seeds[0]} vs seed {seeds[1]}: {_ari(runs[0][0].labels, runs[1][0].labels):.3f}")
    return net, runs


def bench_gmm_levers(n):
    """k-search levers on one fixed UMAP embedding (preset "fast", seed 0): time, k, ARI to the full search."""
    from gelnet.topology import gaussian_mixture_bic

    net, _ = _network(n)
    res = clusters(net, seed=0, preset="fast", keep_embedding=True, k_max=2)  # just the embedding
    X, gseed = res.embedding, res.params["seeds"]["gmm"]
    variants = [
        ("patience 3, tol 1e-3, all points (old 'fast')", dict(k_patience=3)),
        ("patience 1", dict(k_patience=1)),
        ("patience 1, search tol 1e-2", dict(k_patience=1, search_tol=1e-2)),
        ("+ subsample 4000, BIC scaled to N (new 'fast')", dict(k_patience=1, search_tol=1e-2, search_sample=4000)),
        ("+ subsample 2000", dict(k_patience=1, search_tol=1e-2, search_sample=2000)),
        ("new 'fast', k_rtol 0.25", dict(k_patience=1, search_tol=1e-2, search_sample=4000, k_rtol=0.25)),
    ]
    rows, ref = [], None
    for name, kw in variants:
        kw = dict(dict(k_rtol=0.1, n_init=2), **kw)
        t0 = time.perf_counter()
        lab, k, table, _, _ = gaussian_mixture_bic(X, seed=gseed, **kw)
        t = time.perf_counter() - t0
        ref = lab if ref is None else ref
        rows.append((name, t, len(table), k, _ari(ref, lab)))
        print(f"  done {name}: {t:.1f} s", file=sys.stderr, flush=True)
    print(f"\n### k-search levers, one UMAP embedding of {len(X)} particles (10-D), k_rtol 0.1, 2 refit inits\n")
    print("| search | time (s) | fits | k | ARI vs first row |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.1f} | {r[2]} | {r[3]} | {r[4]:.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small network, fewer settings, no full-scale run")
    ap.add_argument("--n", type=int, default=None, help="particles of the settings benchmark (default 600; quick 300)")
    ap.add_argument("--full", type=int, default=9213, help="particles of the full-scale run (the paper's size)")
    ap.add_argument("--levers", action="store_true", help="also compare k-search settings at full scale (~8 min)")
    args = ap.parse_args(argv)
    n = args.n or (300 if args.quick else 600)
    net, what = _network(n)
    print(f"Machine: {os.cpu_count()} cores, no GPU. Network: {what}.")
    bench_walks(_network(2000 if args.quick else args.full)[0], args.quick)
    bench_settings(net, args.quick)
    if not args.quick:
        bench_full(args.full)
        if args.levers:
            bench_gmm_levers(args.full)


if __name__ == "__main__":
    main()
