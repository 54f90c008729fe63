"""Benchmark of gelnet.topology rigid units and edge betweenness against networkx and python-igraph.

    python benchmarks/bench_topology.py [--quick]

On gel-like networks from benchmarks/gelgen.py (2k, 8k, 16k particles): 4-clique
enumeration vs igraph ``cliques(4, 4)``; bipyramids; exact EBC vs igraph
``edge_betweenness(directed=False)`` and (2k only) networkx; then the source-sampling
trade (time, Jaccard overlap of the sampled top-10 % set with the exact one, Spearman
correlation) for k = 100 ... N on 2k and 16k. ``--quick`` skips igraph at 16k and
uses one seed per k. ``--ebc`` runs only exact EBC (gelnet with all threads and with
one, wall and CPU time; igraph; networkx at 2k) and prints the load average.
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from gelgen import gel_network  # noqa: E402

from gelnet.topology import bipyramids, edge_betweenness, tetrahedra, top_fraction  # noqa: E402


def _networkx_ebc(net, b):
    """networkx's exact EBC of the network: (seconds, max relative difference from ``b``)."""
    import networkx as nx

    G = net.to_networkx()
    t0 = time.perf_counter()
    ref = nx.edge_betweenness_centrality(G, normalized=False)
    t_nx = time.perf_counter() - t0
    r = np.array([ref[(a, c)] if (a, c) in ref else ref[(c, a)] for a, c in zip(net.i.tolist(), net.j.tolist())])
    return t_nx, float(np.max(np.abs(r - b) / np.abs(r).max()))


def warm_up(net):
    """Compile / load every kernel variant: batched and one-source, serial and parallel."""
    for k in (10, 200, 400, 2000):
        edge_betweenness(net, k=min(k, net.n_particles), seed=0)


def best_of(f, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def jaccard(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ebc", action="store_true", help="only the exact-EBC rows")
    ap.add_argument("--sampling", action="store_true", help="only the source-sampling trade")
    args = ap.parse_args(argv)
    if args.ebc:
        return ebc_only()
    if args.sampling:
        nets = {n: gel_network(n, seed=1) for n in (2000, 16000)}
        warm_up(nets[2000])
        print(f"load average at start {os.getloadavg()[0]:.1f}")
        return sampling(nets, {n: edge_betweenness(net) for n, net in nets.items()}, args.quick)
    import igraph
    import networkx as nx
    import numba

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba threads "
          f"{numba.get_num_threads()}; python-igraph {igraph.__version__}, networkx {nx.__version__}\n")
    # warm up (compile / load caches)
    nets = {n: gel_network(n, seed=1) for n in (2000, 8000, 16000)}
    warm = nets[2000]
    tetrahedra(warm), bipyramids(warm), warm_up(warm)
    exact = {}
    print("| N | bonds | mean z | 4-cliques | gelnet tetrahedra | igraph cliques(4,4) | bipyramids (time) "
          "| gelnet exact EBC | igraph EBC | networkx EBC | max rel. diff vs igraph / nx |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n, net in nets.items():
        g = igraph.Graph(n=net.n_particles, edges=np.column_stack([net.i, net.j]).tolist())
        t_tet, tet = best_of(lambda: tetrahedra(net), 5)
        t_ig_cl, cl = best_of(lambda: g.cliques(4, 4), 1 if n > 2000 else 3)
        assert len(cl) == tet.count, (len(cl), tet.count)
        t_bp, bp = best_of(lambda: bipyramids(net), 3)
        t_ebc, b = best_of(lambda: edge_betweenness(net), 1)
        exact[n] = b
        diffs = []
        if args.quick and n > 8000:
            t_ig = float("nan")
        else:
            t0 = time.perf_counter()
            bi = np.asarray(g.edge_betweenness(directed=False))  # igraph keeps the edge order given
            t_ig = time.perf_counter() - t0
            diffs.append(np.max(np.abs(bi - b) / np.abs(bi).max()))
        t_nx = float("nan")
        if n == 2000:
            t_nx, err = _networkx_ebc(net, b)
            diffs.append(err)
        z = 2 * net.n_bonds / net.n_particles
        print(f"| {net.n_particles} | {net.n_bonds} | {z:.2f} | {tet.count} | {t_tet * 1e3:.1f} ms | "
              f"{t_ig_cl * 1e3:.0f} ms | {bp.count} ({t_bp * 1e3:.1f} ms) | {t_ebc:.2f} s | {t_ig:.1f} s | {t_nx:.1f} s | "
              f"{' / '.join(f'{d:.1e}' for d in diffs)} |", flush=True)

    sampling(nets, exact, args.quick)


def sampling(nets, exact, quick):
    from scipy.stats import spearmanr

    print("\nSource sampling: mean over seeds (time per call; overlap = Jaccard of top-10 % sets; Spearman rho of all bonds)\n")
    print("| N | k | k/N | seeds | time | overlap (min-max) | Spearman |")
    print("|---|---|---|---|---|---|---|")
    for n in (2000, 16000):
        net = nets[n]
        b = exact[n]
        top = top_fraction(b, 0.1)
        ks = [100, 200, 500, 1000, 2000] if n == 2000 else [100, 200, 500, 1000, 2000, 4000, 8000]
        seeds = (1,) if quick else ((1, 2, 3) if n == 2000 else (1, 2))
        for k in ks:
            times, ovs, rhos = [], [], []
            for s in seeds:
                t0 = time.perf_counter()
                bs = edge_betweenness(net, k=k, seed=s)
                times.append(time.perf_counter() - t0)
                ovs.append(jaccard(top_fraction(bs, 0.1), top))
                rhos.append(spearmanr(bs, b).statistic)
            print(f"| {n} | {k} | {k / n:.4g} | {len(seeds)} | {np.mean(times):.2f} s | {np.mean(ovs):.3f} "
                  f"({min(ovs):.3f}-{max(ovs):.3f}) | {np.mean(rhos):.4f} |", flush=True)


def ebc_only():
    """Exact EBC: gelnet (all threads, then one: wall and CPU seconds), igraph, networkx (2k only)."""
    import igraph
    import networkx as nx
    import numba

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba threads "
          f"{numba.get_num_threads()}; python-igraph {igraph.__version__}, networkx {nx.__version__}; "
          f"load average at start {os.getloadavg()[0]:.1f}\n")
    nets = {n: gel_network(n, seed=1) for n in (2000, 8000, 16000)}
    warm_up(nets[2000])
    print("| N | bonds | gelnet exact EBC, wall (CPU) | gelnet 1 thread, wall (CPU) | igraph EBC | networkx EBC "
          "| max rel. diff vs igraph / nx | load avg |")
    print("|---|---|---|---|---|---|---|---|")
    for n, net in nets.items():
        timed = []
        for n_jobs in (None, 1):
            t0, c0 = time.perf_counter(), time.process_time()
            b = edge_betweenness(net, n_jobs=n_jobs)
            timed.append((time.perf_counter() - t0, time.process_time() - c0))
        g = igraph.Graph(n=net.n_particles, edges=np.column_stack([net.i, net.j]).tolist())
        t0 = time.perf_counter()
        bi = np.asarray(g.edge_betweenness(directed=False))
        t_ig = time.perf_counter() - t0
        diffs = [np.max(np.abs(bi - b) / np.abs(bi).max())]
        t_nx = float("nan")
        if n == 2000:
            t_nx, err = _networkx_ebc(net, b)
            diffs.append(err)
        (w2, c2), (w1, c1) = timed
        print(f"| {net.n_particles} | {net.n_bonds} | {w2:.2f} s ({c2:.2f} s) | {w1:.2f} s ({c1:.2f} s) | {t_ig:.1f} s "
              f"| {t_nx:.1f} s | {' / '.join(f'{d:.1e}' for d in diffs)} | {os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
