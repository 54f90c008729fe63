"""Calibration of gelnet.topology.clusters on planted gels (issue 15): accuracy, stability and cost of the settings.

Usage::

    python benchmarks/bench_planted.py [--part presets|trade|demo|full|all] [--seeds 2] [--quick]

Prints markdown tables (docs/clusters.md, "Calibration on planted gels"):

1. ``presets``: every planted family (:func:`gelnet.topology.planted_gel`, 8 blobs) x the presets "fast",
   "paper", "calibrated" and the Leiden cross-check: ARI against the planted blobs, k, bridge fraction, junction
   bonds labelled SB/MB right, spurious bridges per 1,000 bonds, seed-to-seed ARI, ARI against Leiden, time;
2. ``trade``: one setting changed at a time from "fast" on three families (UMAP n_neighbors, min_dist, dims, walks,
   word2vec dimensions, model-selection criterion, k_max);
3. ``demo``: the demo gel (1,990 particles): k, bridge fraction, seed-to-seed ARI, ARI vs Leiden, time;
4. ``full``: the 9,213-particle gelgen gel (benchmarks/gelgen.py, ``gel_network(9213, seed=1)``): calibrated
   preset, one seed and ``n_seeds=5`` (two worker processes, ``n_jobs=2``), time;
5. ``scale``: the merge criteria (plain modularity, size-free) on gels of 2,000-9,213 particles and planted gels of
   8 and 60 blobs: particles per cluster, bridge fraction, ARI.

``--preset NAME`` / ``--setting NAME`` (repeatable) restrict the rows of ``presets``/``demo`` and ``trade``.

Runs are single-threaded where reproducibility needs it (word2vec ``workers=1``, seeded UMAP); 2 cores are enough.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import gelnet  # noqa: E402
from gelnet.topology import clusters, planted_gel, score_partition  # noqa: E402

#: Planted families: (name, planted_gel options). All have 8 blobs of 50-150 particles unless named otherwise.
FAMILIES = {
    "fcc, monomodal": dict(kind="fcc"),
    "fcc, bimodal": dict(kind="fcc", bimodal=True),
    "rcp, monomodal": dict(kind="rcp"),
    "rcp, bimodal": dict(kind="rcp", bimodal=True),
    "gel (demo cut), bimodal": dict(kind="gel", bimodal=True),
    "gel (community cut), bimodal": dict(kind="gel", bimodal=True, gel_cut="community"),
    "rcp, monomodal, tree, 100-300": dict(kind="rcp", sizes=(100, 300), topology="tree", n_blobs=6),
    "gel, bimodal, small blobs 30-50": dict(kind="gel", bimodal=True, sizes=(30, 50), n_blobs=10),
}
HEADLINE = [f for f in FAMILIES if "small" not in f]
#: The paper preset (~10x the cost) runs on these only.
PAPER_FAMILIES = ["fcc, monomodal", "rcp, bimodal", "gel (demo cut), bimodal"]

PRESETS = {
    "fast": dict(preset="fast"),
    "paper (authors: UMAP n_neighbors 12, min_dist 0)": dict(preset="paper"),
    "calibrated": dict(preset="calibrated"),
    "leiden (cross-check)": dict(method="leiden"),
}

TRADE = {
    "fast": {},
    "umap_neighbors 12": dict(umap_neighbors=12),
    "umap_neighbors 30": dict(umap_neighbors=30),
    "umap_neighbors 60": dict(umap_neighbors=60),
    "umap_neighbors 120": dict(umap_neighbors=120),
    "min_dist 0": dict(umap_min_dist=0.0),
    "umap_dims 3": dict(umap_dims=3),
    "walks 20 x 80": dict(walks_per_node=20, walk_length=80),
    "dimensions 128": dict(dimensions=128),
    "criterion bic-k (paper's text)": dict(criterion="bic-k"),
    "criterion icl": dict(criterion="icl"),
    "k_max 20": dict(k_max=20),
    "merge, modularity resolution 0.5": dict(merge=True, merge_resolution=0.5),
    "merge, modularity resolution 1": dict(merge=True, merge_resolution=1.0),
    "merge, size-free (M = 6,000 bonds)": dict(merge=True),
    "umap_neighbors 60 + merge at resolution 0.5 (calibrated before session 9)": dict(umap_neighbors=60, merge=True,
                                                                                      merge_resolution=0.5),
    "umap_neighbors 60 + size-free merge (= calibrated)": dict(umap_neighbors=60, merge=True),
    "umap_neighbors 120 + size-free merge": dict(umap_neighbors=120, merge=True),
}
TRADE_FAMILIES = ["fcc, monomodal", "rcp, bimodal"]


def _ari(a, b):
    from sklearn.metrics import adjusted_rand_score

    m = (a >= 0) & (b >= 0)
    return float(adjusted_rand_score(a[m], b[m]))


def _planted(name, seed=11):
    g = planted_gel(**dict(dict(n_blobs=8, sizes=(50, 150)), **FAMILIES[name]), seed=seed)
    return g, g.network()


def _runs(net, opts, seeds):
    out = []
    for s in seeds:
        t0 = time.perf_counter()
        r = clusters(net, seed=s, **opts)
        out.append((r, time.perf_counter() - t0))
    return out


def _row(g, net, runs, ref):
    scores = [score_partition(g, r.labels, net) for r, _ in runs]
    pair = [_ari(runs[a][0].labels, runs[b][0].labels) for a in range(len(runs)) for b in range(a + 1, len(runs))]
    mean = {k: float(np.mean([s[k] for s in scores])) for k in scores[0]}
    return dict(mean, ari_min=min(s["ari"] for s in scores), seed_ari=float(np.mean(pair)) if pair else float("nan"),
                ari_leiden=float(np.mean([_ari(r.labels, ref) for r, _ in runs])),
                time=float(np.mean([t for _, t in runs])), ks="/".join(str(s["k"]) for s in scores))


def _print_rows(title, rows, first="setting"):
    print(f"\n### {title}\n")
    print(f"| {first} | family | ARI (min) | k | bridge fraction | junctions SB/MB right | spurious / 1000 bonds "
          "| seed-to-seed ARI | ARI vs Leiden | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, fam, r in rows:
        print(f"| {name} | {fam} | {r['ari']:.2f} ({r['ari_min']:.2f}) | {r['ks']} | {r['bridge_fraction']:.3f} "
              f"| {r['junctions_right']:.2f} | {r['spurious_per_1000']:.1f} | {r['seed_ari']:.2f} "
              f"| {r['ari_leiden']:.2f} | {r['time']:.1f} |", flush=True)


def bench_presets(seeds, families=None, presets=None):
    rows = []
    for fam in families or FAMILIES:
        g, net = _planted(fam)
        ref = clusters(net, seed=0, method="leiden").labels
        print(f"  {fam}: N = {net.n_particles}, modularity of the planted partition {_q(net, g.labels):.3f}, of "
              f"Leiden's {_q(net, ref):.3f} (k = {ref.max() + 1})", file=sys.stderr, flush=True)
        QS.append((fam, net.n_particles, _q(net, g.labels), _q(net, ref), int(ref.max() + 1)))
        for name in presets or PRESETS:
            opts = PRESETS[name]
            if opts.get("preset") == "paper" and fam not in PAPER_FAMILIES:
                continue
            s = seeds[:1] if opts.get("preset") == "paper" else seeds  # the paper preset costs ~10x
            rows.append((name, f"{fam} (N = {net.n_particles})", _row(g, net, _runs(net, opts, s), ref)))
            print(f"  done {fam} / {name}", file=sys.stderr, flush=True)
    _print_rows(f"Presets on planted gels (8 blobs unless noted; seeds {list(seeds)}; 'paper' one seed)", rows,
                "preset")
    print("\n| family | N | modularity of the planted partition | of Leiden's (resolution 1) | Leiden's k |")
    print("|---|---|---|---|---|")
    for fam, n, qp, ql, kl in QS:
        print(f"| {fam} | {n} | {qp:.3f} | {ql:.3f} | {kl} |")
    return rows


QS = []


def _q(net, labels):
    import networkx as nx

    g = nx.Graph(list(zip(net.i.tolist(), net.j.tolist())))
    return float(nx.community.modularity(g, [set(np.flatnonzero(labels == c).tolist()) for c in np.unique(labels)]))


def bench_trade(seeds, families=None, settings=None):
    rows = []
    for fam in families or TRADE_FAMILIES:
        g, net = _planted(fam)
        ref = clusters(net, seed=0, method="leiden").labels
        for name, opts in TRADE.items():
            if settings and name not in settings:
                continue
            rows.append((name, fam, _row(g, net, _runs(net, dict(preset="fast", **opts), seeds), ref)))
            print(f"  done {fam} / {name}", file=sys.stderr, flush=True)
    _print_rows(f"One setting at a time from 'fast' (seeds {list(seeds)})", rows)
    return rows


def bench_demo(seeds, presets=None):
    net = gelnet.topology.contact_network(gelnet.datasets.demo_gel())
    t0 = time.perf_counter()
    ref = clusters(net, seed=0, method="leiden")
    t_ref = time.perf_counter() - t0
    print(f"\n### Demo gel ({net.n_particles} particles, {net.n_bonds} bonds; seeds {list(seeds)})\n")
    print("| preset | k | bridge fraction | SB / MB bonds | seed-to-seed ARI | ARI vs Leiden | time (s) |")
    print("|---|---|---|---|---|---|---|")
    for name, opts in PRESETS.items():
        if presets and name not in presets:
            continue
        if opts.get("method") == "leiden":
            runs = [(ref, t_ref)] + _runs(net, opts, seeds[1:])
        else:
            runs = _runs(net, opts, seeds[:1] if opts.get("preset") == "paper" else seeds)
        b = [gelnet.topology.bridge_table(net, r).counts for r, _ in runs]
        pair = [_ari(runs[a][0].labels, runs[c][0].labels) for a in range(len(runs)) for c in range(a + 1, len(runs))]
        frac = np.mean([(x["SB"] + x["MB"]) / net.n_bonds for x in b])
        print(f"| {name} | {'/'.join(str(r.k) for r, _ in runs)} | {frac:.3f} | "
              f"{'/'.join(str(x['SB']) for x in b)} / {'/'.join(str(x['MB']) for x in b)} | "
              f"{np.mean(pair) if pair else float('nan'):.2f} | "
              f"{np.mean([_ari(r.labels, ref.labels) for r, _ in runs]):.2f} | "
              f"{np.mean([t for _, t in runs]):.1f} |", flush=True)


def bench_full(n=9213, n_seeds=5):
    from gelgen import gel_network

    net = gel_network(n, seed=1)
    print(f"\n### Full scale: gelgen gel_network({n}, seed=1), {net.n_particles} particles, {net.n_bonds} bonds\n")
    print("| run | k | bridge fraction | seed agreement (ARI) | time (s) | stages (s) |")
    print("|---|---|---|---|---|---|")
    for name, opts in (("calibrated, 1 seed", dict(preset="calibrated")),
                       (f"calibrated, n_seeds={n_seeds}, n_jobs=2", dict(preset="calibrated", n_seeds=n_seeds, n_jobs=2)),
                       ("fast, 1 seed", dict(preset="fast")), ("leiden", dict(method="leiden"))):
        t0 = time.perf_counter()
        r = clusters(net, seed=0, **opts)
        t = time.perf_counter() - t0
        c = gelnet.topology.bridge_table(net, r).counts
        st = ", ".join(f"{k} {v:.1f}" for k, v in r.timings.items() if k != "total")
        print(f"| {name} | {r.k} | {(c['SB'] + c['MB']) / net.n_bonds:.3f} | {r.seed_agreement:.2f} | {t:.1f} | {st} |",
              flush=True)


#: Merge criteria compared by ``--part scale`` (applied to the same validated mixture partitions).
MERGES = {"modularity, resolution 0.5 (before session 9)": dict(resolution=0.5),
          "modularity, resolution 1": dict(resolution=1.0),
          "size-free, M = 4,000": dict(reference_bonds=4000.0),
          "size-free, M = 6,000 (calibrated)": dict(reference_bonds=6000.0),
          "size-free, M = 10,000": dict(reference_bonds=10000.0)}


def bench_scale(seeds):
    """Cluster size against system size: the calibrated preset's mixture (``merge=False``), then each merge criterion
    of MERGES, on gelgen gels of 2,000, 4,500 and 9,213 particles and on 8 and 60 planted rcp blobs."""
    from gelgen import gel_network

    from gelnet.topology import merge_clusters

    systems = [(f"gelgen gel, N = {n}", None, gel_network(n, seed=1), seeds if n < 9000 else seeds[:1])
               for n in (2000, 4500, 9213)]
    for name, kw in (("planted rcp tree, 6 blobs of 100-300", dict(kind="rcp", sizes=(100, 300), topology="tree",
                                                                    n_blobs=6, seed=11)),
                     ("planted rcp tree, 60 blobs of 50-150", dict(kind="rcp", n_blobs=60, topology="tree",
                                                                   packing=0.02, seed=5))):
        g = planted_gel(**kw)
        systems.append((name, g, g.network(), seeds[:1]))
    print("\n### Merge criterion against system size (calibrated mixture, then each merge)\n")
    print("| merge | " + " | ".join(f"{name} ({net.n_bonds} bonds)" for name, _, net, _ in systems) + " |")
    print("|---|" + "---|" * len(systems))
    pre = []
    for name, g, net, ss in systems:
        pre.append([clusters(net, seed=s, preset="calibrated", merge=False).labels for s in ss])
        print(f"  mixture done: {name}", file=sys.stderr, flush=True)
    for crit, kw in MERGES.items():
        cells = []
        for (name, g, net, _), labs in zip(systems, pre):
            out = [merge_clusters(net, lab, **kw) for lab in labs]
            k = np.mean([o.max() + 1 for o in out])
            bf = np.mean([(lambda c: (c["SB"] + c["MB"]) / net.n_bonds)(gelnet.topology.bridge_table(net, o).counts)
                          for o in out])
            cell = f"{net.n_particles / k:.0f} per cluster, {100 * bf:.1f} % bridges"
            if g is not None:
                sc = score_partition(g, out[0], net)
                cell = f"ARI {sc['ari']:.3f}, k = {sc['k']}, {sc['spurious_per_1000']:.1f} spurious / 1000"
            cells.append(cell)
        print(f"| {crit} | " + " | ".join(cells) + " |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("presets", "trade", "demo", "full", "scale", "all"))
    ap.add_argument("--seeds", type=int, default=2, help="seeds per setting (seed-to-seed ARI needs 2)")
    ap.add_argument("--quick", action="store_true", help="two families, no paper preset")
    ap.add_argument("--family", action="append", default=None, help="restrict to these families (repeatable)")
    ap.add_argument("--preset", action="append", default=None, help="restrict to these rows of PRESETS (repeatable)")
    ap.add_argument("--setting", action="append", default=None, help="restrict to these rows of TRADE (repeatable)")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds))
    print(f"Machine: {os.cpu_count()} cores. gelnet {gelnet.__version__}.")
    fams = args.family
    if args.part in ("presets", "all"):
        presets = [p for p in (args.preset or PRESETS) if not (args.quick and "paper" in p)]
        bench_presets(seeds, fams or (HEADLINE[:2] if args.quick else None), presets)
    if args.part in ("trade", "all"):
        bench_trade(seeds, fams, args.setting)
    if args.part in ("demo", "all"):
        bench_demo(seeds, args.preset)
    if args.part in ("scale", "all"):
        bench_scale(seeds)
    if args.part in ("full", "all"):
        bench_full()


if __name__ == "__main__":
    main()
