"""Edge betweenness against analytic cases, networkx, an exact rational Brandes, and itself (sources, k, threads)."""

from __future__ import annotations

import itertools
import math
from collections import deque
from fractions import Fraction

import networkx as nx
import numpy as np
import pytest

from gelnet.errors import InvalidInputError
from gelnet.topology import ContactNetwork, ccdf, edge_betweenness, sampling_for_overlap, top_fraction


def net_from(g: nx.Graph) -> ContactNetwork:
    g = nx.convert_node_labels_to_integers(g)
    edges = np.array(list(g.edges()), dtype=np.int64).reshape(-1, 2)
    return ContactNetwork.from_edges(edges[:, 0], edges[:, 1], n_particles=g.number_of_nodes())


def nx_ebc(net: ContactNetwork, **kw):
    g = net.to_networkx()
    ref = nx.edge_betweenness_centrality(g, **kw)
    return np.array([ref[(a, b)] if (a, b) in ref else ref[(b, a)] for a, b in zip(net.i.tolist(), net.j.tolist())])


def random_graph(seed, n=60, p=0.07, parts=1):
    g = nx.disjoint_union_all([nx.gnp_random_graph(n, p, seed=seed + k) for k in range(parts)])
    g.add_nodes_from(range(g.number_of_nodes(), g.number_of_nodes() + 2))  # isolated particles
    return net_from(g)


@pytest.mark.parametrize("n", [2, 3, 7, 12])
def test_path_graph_is_analytic(n):
    net = net_from(nx.path_graph(n))
    k = np.arange(n - 1)
    expected = (k + 1) * (n - k - 1)  # pairs split by the bond
    for method in ("numba", "python"):
        np.testing.assert_allclose(edge_betweenness(net, method=method), expected, rtol=1e-12)


@pytest.mark.parametrize("n", [3, 6, 20])
def test_star_graph_is_analytic(n):
    net = net_from(nx.star_graph(n - 1))  # centre 0, n - 1 leaves
    np.testing.assert_allclose(edge_betweenness(net), np.full(n - 1, n - 1.0), rtol=1e-12)
    np.testing.assert_allclose(edge_betweenness(net, normalized="bonds"), np.ones(n - 1), rtol=1e-12)
    np.testing.assert_allclose(edge_betweenness(net, normalized="pairs"), np.full(n - 1, 2.0 / n), rtol=1e-12)


@pytest.mark.parametrize("parts", [1, 3])
def test_random_graphs_against_networkx(seed, parts):
    net = random_graph(seed % 100000, parts=parts)  # parts > 1: disconnected
    ref = nx_ebc(net, normalized=False)
    for method in ("numba", "python"):
        b = edge_betweenness(net, method=method)
        np.testing.assert_allclose(b, ref, rtol=1e-9, atol=0)
        np.testing.assert_allclose(edge_betweenness(net, normalized="bonds", method=method), ref / net.n_bonds, rtol=1e-9)
    # networkx normalized=True for undirected graphs divides the unordered-pair sum by N(N-1)/2
    np.testing.assert_allclose(edge_betweenness(net, normalized="pairs"), nx_ebc(net, normalized=True), rtol=1e-9)


def test_numba_matches_python_and_thread_counts(rng, monkeypatch):
    from gelnet.topology import _centrality_kernels

    monkeypatch.setattr(_centrality_kernels, "SERIAL_WORK", 0)  # exercise the parallel kernel on a small graph
    pts = rng.random((250, 3)) * 7
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    i, j = np.nonzero(np.triu(d < 1.2, 1))
    net = ContactNetwork.from_edges(i, j, n_particles=len(pts))
    ref = edge_betweenness(net, method="python")
    for n_jobs in (1, 2, -1):
        np.testing.assert_allclose(edge_betweenness(net, n_jobs=n_jobs), ref, rtol=1e-12)


@pytest.mark.parametrize("lanes", [1, 3, 16, 64])
def test_batched_kernel_any_lanes_and_source_order(rng, lanes, monkeypatch):
    """Multi-source batches (partial last batch, sources in several components, unsorted) equal the python reference.

    lanes = 1 is the one-source-at-a-time kernel used for sparse sources.
    """
    from gelnet.topology import _centrality_kernels as K

    monkeypatch.setattr(K, "SERIAL_WORK", 0)  # n_chunks = 2 runs the parallel kernels

    net = random_graph(int(rng.integers(10**6)), n=70, p=0.06, parts=3)  # 212 particles: several batches of 64
    src = rng.permutation(net.n_particles)[: int(rng.integers(1, net.n_particles))]
    args = (net.indptr, net.indices, net.bond_index, src, net.n_bonds)
    ref = K.brandes_python(*args)
    np.testing.assert_allclose(K.brandes_numba(*args, 1, lanes=lanes), ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(K.brandes_numba(*args, 2, lanes=lanes), ref, rtol=1e-12, atol=1e-12)


def test_batched_kernel_lane_choice():
    from gelnet.topology import _centrality_kernels as K

    assert K.lanes_for(16000) == 64 and K.lanes_for(16000, 16000) == 64 and K.lanes_for(16000, 4000) == 16
    assert K.lanes_for(16000, 8000) == 16 and K.lanes_for(16000, 12000) == 64
    assert K.lanes_for(16000, 1000) == 1  # sparse sources: the scalar kernel
    assert K.lanes_for(16000, 1000, span=1000) == 64  # a contiguous block of labels (a worker's share)
    assert 16 * K.lanes_for(10**8) * 10**8 <= K.LANE_BYTES or K.lanes_for(10**8) == 1
    assert K.lanes_for(0) == 64


def test_permutation_invariance(rng):
    net = random_graph(int(rng.integers(10**6)), n=80, p=0.06)
    perm = rng.permutation(net.n_particles)
    net2 = ContactNetwork.from_edges(perm[net.i], perm[net.j], n_particles=net.n_particles)
    ids = net2.bond_id(perm[net.i], perm[net.j])
    np.testing.assert_allclose(edge_betweenness(net2)[ids], edge_betweenness(net), rtol=1e-12)


# ---------------------------------------------------------------------------- overflow


def diamond_ladder(m):
    """m diamonds in series: hub_k - {x_k, y_k} - hub_{k+1}; 2**m shortest paths end to end."""
    edges = []
    for k in range(m):
        h, x, y, h2 = 3 * k, 3 * k + 1, 3 * k + 2, 3 * k + 3
        edges += [(h, x), (h, y), (x, h2), (y, h2)]
    i, j = zip(*edges)
    return ContactNetwork.from_edges(i, j, n_particles=3 * m + 1)


def exact_brandes(net):
    """Brandes with python ints for path counts and Fractions for dependencies (no rounding at all)."""
    n = net.n_particles
    nbrs = [list(zip(net.neighbors(p).tolist(), net.bond_index[net.indptr[p] : net.indptr[p + 1]].tolist())) for p in range(n)]
    acc = [Fraction(0)] * net.n_bonds
    max_sigma = 0
    for s in range(n):
        dist, sigma, pred, stack = [-1] * n, [0] * n, [[] for _ in range(n)], []
        dist[s], sigma[s] = 0, 1
        q = deque([s])
        while q:
            v = q.popleft()
            stack.append(v)
            for w, e in nbrs[v]:
                if dist[w] < 0:
                    dist[w] = dist[v] + 1
                    q.append(w)
                if dist[w] == dist[v] + 1:
                    sigma[w] += sigma[v]
                    pred[w].append((v, e))
        max_sigma = max(max_sigma, max(sigma))
        delta = [Fraction(0)] * n
        while stack:
            w = stack.pop()
            for v, e in pred[w]:
                c = Fraction(sigma[v], sigma[w]) * (1 + delta[w])
                acc[e] += c
                delta[v] += c
    return [x / 2 for x in acc], max_sigma


def test_ladder_with_int64_overflowing_path_counts():
    net = diamond_ladder(66)
    exact, max_sigma = exact_brandes(net)
    assert max_sigma > 2**63  # int64 path counts would overflow here
    for method in ("numba", "python"):
        b = edge_betweenness(net, method=method)
        np.testing.assert_allclose(b, np.array([float(x) for x in exact]), rtol=1e-12)


def test_ladder_against_networkx():
    net = diamond_ladder(40)
    np.testing.assert_allclose(edge_betweenness(net), nx_ebc(net, normalized=False), rtol=1e-9)


# ---------------------------------------------------------------------------- sources and sampling


def test_sources_partition_sums_to_full(rng):
    net = random_graph(int(rng.integers(10**6)), n=70, p=0.06, parts=2)
    full = edge_betweenness(net)
    chunks = np.array_split(rng.permutation(net.n_particles), 4)
    parts = [edge_betweenness(net, sources=c) for c in chunks]
    np.testing.assert_allclose(np.sum(parts, axis=0), full, rtol=1e-12, atol=1e-12)
    parts_b = [edge_betweenness(net, sources=c, normalized="bonds") for c in chunks]
    np.testing.assert_allclose(np.sum(parts_b, axis=0), full / net.n_bonds, rtol=1e-12, atol=1e-14)


def test_sources_equal_networkx_subset(rng):
    net = random_graph(int(rng.integers(10**6)), n=50, p=0.08)
    src = np.sort(rng.choice(net.n_particles, 12, replace=False))
    g = net.to_networkx()
    ref = nx.edge_betweenness_centrality_subset(g, src.tolist(), list(g.nodes), normalized=False)
    ref = np.array([ref[(a, b)] if (a, b) in ref else ref[(b, a)] for a, b in zip(net.i.tolist(), net.j.tolist())])
    np.testing.assert_allclose(edge_betweenness(net, sources=src), ref, rtol=1e-9, atol=1e-12)


def test_sampled_sources_follow_the_documented_draw(seed):
    net = random_graph(seed % 100000, n=60, p=0.08)
    n, k = net.n_particles, 17
    src = np.random.default_rng(seed).choice(n, k, replace=False)
    np.testing.assert_allclose(edge_betweenness(net, k=k, seed=seed), n / k * edge_betweenness(net, sources=src), rtol=1e-12)
    np.testing.assert_allclose(edge_betweenness(net, k=n, seed=seed), edge_betweenness(net), rtol=1e-12)
    # the same seed gives the same answer
    np.testing.assert_array_equal(edge_betweenness(net, k=k, seed=seed), edge_betweenness(net, k=k, seed=seed))


def test_sampling_is_unbiased_over_all_subsets():
    net = net_from(nx.lollipop_graph(4, 4))
    n, k = net.n_particles, 3
    subsets = list(itertools.combinations(range(n), k))
    mean = np.mean([n / k * edge_betweenness(net, sources=list(s)) for s in subsets], axis=0)
    np.testing.assert_allclose(mean, edge_betweenness(net), rtol=1e-12)


def test_sampling_for_overlap_is_monotone_and_exact_at_one():
    ks = [sampling_for_overlap(t, 16000) for t in (0.5, 0.7, 0.8, 0.9, 0.95)]
    assert ks == sorted(ks) and 1 <= ks[0] and ks[-1] <= 16000
    assert sampling_for_overlap(1.0, 16000) == 16000
    assert sampling_for_overlap(0.999, 2000) == 2000
    net = random_graph(3, n=40)
    np.testing.assert_allclose(edge_betweenness(net, target_overlap=1.0), edge_betweenness(net), rtol=1e-12)


def test_bad_arguments():
    net = random_graph(1, n=20)
    with pytest.raises(InvalidInputError, match="'normalized' parameter of edge_betweenness"):
        edge_betweenness(net, normalized="True")
    with pytest.raises(InvalidInputError, match="at most one of"):
        edge_betweenness(net, k=3, sources=[1, 2])
    with pytest.raises(InvalidInputError, match="'k' parameter"):
        edge_betweenness(net, k=0)
    with pytest.raises(InvalidInputError, match="repeat"):
        edge_betweenness(net, sources=[1, 1])
    with pytest.raises(InvalidInputError, match="'n_jobs'"):
        edge_betweenness(net, n_jobs=0)
    empty = ContactNetwork.from_edges([], [], n_particles=3)
    assert edge_betweenness(empty, normalized="bonds").shape == (0,)


# ---------------------------------------------------------------------------- top_fraction and ccdf


def test_top_fraction_counts_and_ties():
    v = np.array([5.0, 1.0, 3.0, 3.0, 3.0, 0.0, 2.0, 4.0, 3.0, 1.0])
    m = top_fraction(v, 0.3)  # ceil(3) = 3: 5, 4, then the lowest-index 3.0
    assert np.flatnonzero(m).tolist() == [0, 2, 7]
    assert np.flatnonzero(top_fraction(v, 0.3, ties="include")).tolist() == [0, 2, 3, 4, 7, 8]
    assert np.flatnonzero(top_fraction(v, 0.3, ties="exclude")).tolist() == [0, 7]
    assert top_fraction(v, 0.0).sum() == 0 and top_fraction(v, 1.0).all()
    assert top_fraction(np.arange(30.0), 0.1).sum() == 3  # 0.1 * 30 is 3.0000000000000004
    assert top_fraction(np.arange(5.0), 0.1).sum() == 1  # at least the fraction asked for
    # near-equal values (last-bit noise) are ties, broken by index
    w = np.array([1.0, 1.0 + 1e-15, 1.0 - 1e-15, 0.5])
    assert np.flatnonzero(top_fraction(w, 0.25)).tolist() == [0]
    assert np.flatnonzero(top_fraction(w, 0.25, rtol=0)).tolist() == [1]


def test_top_fraction_against_sorting(rng):
    v = rng.integers(0, 20, size=500).astype(float)  # many ties
    for f in (0.05, 0.1, 0.37):
        m = top_fraction(v, f)
        k = math.ceil(f * len(v) - 1e-9)
        assert m.sum() == k
        order = sorted(range(len(v)), key=lambda e: (-v[e], e))
        assert set(np.flatnonzero(m)) == set(order[:k])


def test_ccdf_against_brute_force(rng):
    v = np.round(rng.random(200) * 5, 1)
    masks = {"a": rng.random(200) < 0.3, "b": rng.random(200) < 0.6, "empty": np.zeros(200, bool)}
    df = ccdf(v, masks)
    assert set(df["class"]) == {"a", "b"}
    for name in ("a", "b"):
        sub = df[df["class"] == name]
        x = v[masks[name]]
        assert sub["value"].tolist() == sorted(set(x.tolist()))
        np.testing.assert_allclose(sub["ccdf"], [(x >= t).mean() for t in sub["value"]])
        assert (sub["n"] == len(x)).all()
    strict = ccdf(v, masks, inclusive=False)
    sub = strict[strict["class"] == "a"]
    np.testing.assert_allclose(sub["ccdf"], [(v[masks["a"]] > t).mean() for t in sub["value"]])
    labels = np.where(masks["a"], "x", "y")
    by_label = ccdf(v, labels)
    assert set(by_label["class"]) == {"x", "y"}
