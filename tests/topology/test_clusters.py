"""Clusters: k search vs exhaustive sweep, real-space validation rules, and the full pipeline on planted partitions."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

import gelnet
from gelnet.topology import ContactNetwork, bridge_table, clusters, gaussian_mixture_bic, validate_clusters
from gelnet.errors import InvalidInputError
from gelnet.topology._clusters import search_k

# ----------------------------------------------------------------------------- helpers


def planted_network(rng, sizes, links, *, z=30.0, extra_component=0, isolated=0):
    """Dense random clusters (each pair bonded with probability z/(n-1), connected), placed as
    random 3D packings in balls along x in a periodic box, joined by ``links`` = [(a, b, n_bonds)].

    Returns the network (with a frame) and the planted labels (-1 for the extra component and
    isolated particles)."""
    edges, labels, pos = [], [], []
    off = 0
    for c, n in enumerate(sizes):
        while True:
            iu = np.triu_indices(n, 1)
            keep = rng.random(len(iu[0])) < z / (n - 1)
            e = np.stack([iu[0][keep], iu[1][keep]], 1)
            if nx.is_connected(nx.Graph(list(map(tuple, e)))) and len(nx.Graph(list(map(tuple, e)))) == n:
                break
        edges.append(e + off)
        labels.append(np.full(n, c))
        r = 3.0 * rng.random(n) ** (1 / 3)
        d = rng.normal(size=(n, 3))
        pos.append(np.array([12.0 * c - 24.0, 0.0, 0.0]) + d / np.linalg.norm(d, axis=1)[:, None] * r[:, None])
        off += n
    labels = np.concatenate(labels)
    for a, b, m in links:
        A = rng.choice(np.flatnonzero(labels == a), m, replace=False)
        B = rng.choice(np.flatnonzero(labels == b), m, replace=False)
        edges.append(np.stack([A, B], 1))
    if extra_component:
        iu = np.triu_indices(extra_component, 1)
        edges.append(np.stack(iu, 1) + off)
        pos.append(rng.random((extra_component, 3)) * 3 + [0, 20, 0])
        off += extra_component
    pos.append(rng.random((isolated, 3)) * 3 + [0, -20, 0])
    n_tot = off + isolated
    labels = np.concatenate([labels, np.full(n_tot - len(labels), -1)])
    frame = gelnet.Frame(np.concatenate(pos), np.full(n_tot, 0.5), gelnet.Box.cube(80.0))
    e = np.concatenate(edges)
    return ContactNetwork.from_edges(e[:, 0], e[:, 1], frame=frame), labels


def _connected_clusters(net, labels):
    g = net.to_networkx()
    return all(nx.is_connected(g.subgraph(np.flatnonzero(labels == c))) for c in np.unique(labels[labels >= 0]))


def _same_partition(a, b):
    return adjusted_rand_score(a, b) == 1.0


# ----------------------------------------------------------------------------- k search


@pytest.mark.parametrize("method", ["golden", "coarse-to-fine"])
def test_search_finds_minimum_of_unimodal_curves(rng, method):
    for _ in range(30):
        k_max = int(rng.integers(5, 600))
        k0 = int(rng.integers(1, k_max + 1))
        slope = rng.uniform(0.5, 5.0)
        noise = rng.uniform(0, slope / 2, k_max + 2)  # noisy but still strictly unimodal
        shape = rng.choice(["abs", "log"])

        def f(k):
            base = abs(k - k0) if shape == "abs" else (np.log(k) - np.log(k0)) ** 2 * 1e4 + abs(k - k0)
            return slope * base + noise[k]

        kb, cache = search_k(f, 1, k_max, method)
        ke, full = search_k(f, 1, k_max, "exhaustive")
        assert kb == ke == k0
        assert len(full) == k_max
        if k_max > 100:
            assert len(cache) < k_max / 3  # and it is much cheaper
        assert all(cache[k] == full[k] for k in cache)
        kr, cr = search_k(f, 1, k_max, method, rtol=0.1)  # the "fast" preset's tolerance
        assert abs(kr - k0) <= max(8, 0.15 * k0)
        # the "fast" preset's patience 1 (stop at the first grid point above the minimum) is exact on
        # strictly unimodal curves, and its rtol search stays as close as with patience 3
        kp, _ = search_k(f, 1, k_max, method, patience=1)
        assert kp == k0
        kpr, _ = search_k(f, 1, k_max, method, rtol=0.1, patience=1)
        assert abs(kpr - k0) <= max(8, 0.15 * k0)


def test_search_exhaustive_tie_goes_to_smallest_k():
    kb, _ = search_k(lambda k: 0.0 if k in (4, 9) else 1.0, 1, 12, "exhaustive")
    assert kb == 4


def test_gmm_search_matches_exhaustive_on_planted_blobs(rng):
    k_true = int(rng.integers(2, 6))
    # well separated blobs (centres >= 12 sigma apart, so no point of one blob is nearer another: a draw of
    # normal(scale=12) centres can put two blobs within a few sigma) with enough points that no fit degenerates
    while True:
        centres = rng.normal(scale=12.0, size=(k_true, 4))
        d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)[np.triu_indices(k_true, 1)]
        if d.min() >= 12.0:
            break
    pts = np.concatenate([c + rng.normal(size=(60, 4)) for c in centres])
    truth = np.repeat(np.arange(k_true), 60)
    seed = int(rng.integers(2**31))
    lab_e, k_e, table_e, _, _ = gaussian_mixture_bic(pts, seed=seed, k_search="exhaustive", k_max=10, n_init=2)
    assert k_e == k_true and list(table_e.k) == list(range(1, 11))
    for method in ("golden", "coarse-to-fine"):
        lab_s, k_s, table_s, bic_refit, _ = gaussian_mixture_bic(pts, seed=seed, k_search=method, k_max=10, n_init=2)
        assert k_s == k_e
        # the curve does not depend on the search: same BIC at every k both evaluated
        merged = table_s.merge(table_e, on="k", suffixes=("_s", "_e"))
        np.testing.assert_array_equal(merged.bic_s, merged.bic_e)
        assert bic_refit <= table_s.set_index("k").bic[k_s] + 1e-9
        assert adjusted_rand_score(truth, lab_s) == 1.0 and _same_partition(lab_s, lab_e)


def test_gmm_search_on_a_subsample_finds_the_full_data_k(rng):
    """search_sample: mixtures of the search fitted on a subsample, BIC scaled to N, final refit on all."""
    k_true = int(rng.integers(2, 6))
    while True:  # well-separated unit clusters (>= 8 sigma apart), so that k_true is the answer on any half of them
        centres = rng.normal(scale=12.0, size=(k_true, 4))
        if min(np.linalg.norm(a - c) for n, a in enumerate(centres) for c in centres[n + 1:]) >= 8.0:
            break
    pts = np.concatenate([c + rng.normal(size=(200, 4)) for c in centres])
    truth = np.repeat(np.arange(k_true), 200)
    seed = int(rng.integers(2**31))
    full = gaussian_mixture_bic(pts, seed=seed, k_max=10, n_init=2)
    sub = gaussian_mixture_bic(pts, seed=seed, k_max=10, n_init=2, search_sample=len(pts) // 2, k_patience=1,
                               search_tol=1e-2)
    assert sub[1] == full[1] == k_true
    # same k -> the same final refit on all points (seeded by k): identical labels and refit BIC
    np.testing.assert_array_equal(sub[0], full[0])
    assert sub[3] == full[3]
    assert adjusted_rand_score(truth, full[0]) >= 0.9
    # the scaled subsample BIC estimates the full-data BIC: same scale, not the same numbers
    at = sub[2].set_index("k").bic[k_true]
    assert at != full[2].set_index("k").bic[k_true]
    assert abs(at - full[3]) < 0.03 * abs(full[3])
    # reproducible bit for bit; a sample >= N is the full search
    again = gaussian_mixture_bic(pts, seed=seed, k_max=10, n_init=2, search_sample=len(pts) // 2, k_patience=1,
                                 search_tol=1e-2)
    np.testing.assert_array_equal(again[0], sub[0])
    np.testing.assert_array_equal(again[2].to_numpy(), sub[2].to_numpy())
    same = gaussian_mixture_bic(pts, seed=seed, k_max=10, n_init=2, search_sample=len(pts))
    np.testing.assert_array_equal(same[2].to_numpy(), full[2].to_numpy())
    with pytest.raises(ValueError, match="'search_sample' parameter of gaussian_mixture_bic must be an int >= 2"):
        gaussian_mixture_bic(pts, search_sample=1)


def test_exact_knn_matches_brute_force(rng):
    from scipy.spatial.distance import cdist

    from gelnet.topology._clusters import _exact_knn

    x = rng.normal(size=(300, 16))
    ind, dist = _exact_knn(x, 15)
    d = cdist(x, x)
    ref = np.sort(d, axis=1)[:, :15]
    np.testing.assert_allclose(dist, ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(ind[:, 0], np.arange(300))  # self first, as umap-learn expects
    np.testing.assert_allclose(np.take_along_axis(d, ind.astype(np.int64), 1), ref, rtol=1e-5, atol=1e-5)


# ----------------------------------------------------------------------------- validation rules


def _piece_network(big, small_pieces, links, frame=None):
    """Cluster 0 = a path of ``big`` particles plus separate paths of the given sizes; clusters
    1 and 2 are 5-cliques. ``links[p] = (bonds to cluster 1, bonds to cluster 2)`` for small piece p.
    The big piece is bonded to cluster 1 so the graph is connected."""
    edges, lab = [], []
    nodes = 0

    def path(n, label):
        nonlocal nodes
        ids = np.arange(nodes, nodes + n)
        edges.extend(zip(ids[:-1], ids[1:]))
        lab.extend([label] * n)
        nodes += n
        return ids

    def clique(n, label):
        nonlocal nodes
        ids = np.arange(nodes, nodes + n)
        edges.extend((a, b) for a in ids for b in ids if a < b)
        lab.extend([label] * n)
        nodes += n
        return ids

    big_ids = path(big, 0)
    pieces = [path(s, 0) for s in small_pieces]
    c1, c2 = clique(5, 1), clique(5, 2)
    edges.append((big_ids[0], c1[0]))
    edges.append((c1[1], c2[1]))
    for ids, (n1, n2) in zip(pieces, links):
        for t in range(n1):
            edges.append((ids[t % len(ids)], c1[2 + t % 3]))
        for t in range(n2):
            edges.append((ids[-1 - t % len(ids)], c2[2 + t % 3]))
    e = np.array(edges)
    net = ContactNetwork.from_edges(e[:, 0], e[:, 1], n_particles=nodes, frame=frame)
    return net, np.array(lab), big_ids, pieces, c1, c2


def test_connected_labels_are_unchanged(rng):
    net, lab, *_ = _piece_network(10, [], [])
    out, rep = validate_clusters(net, lab)
    assert _same_partition(out, lab) and rep.n_disconnected == 0 and len(rep.events) == 0


@pytest.mark.parametrize("big, small", [(19, 1), (9, 1), (18, 2), (90, 10)])
def test_keep_largest_at_or_above_90_percent(big, small):
    net, lab, big_ids, (piece,), c1, c2 = _piece_network(big, [small], [(2, 1)])
    out, rep = validate_clusters(net, lab)
    assert (out[piece] == out[c1[0]]).all()  # reassigned to the neighbour with most bonds
    assert len(np.unique(out)) == 3 and rep.n_reassigned == small and rep.n_new_clusters == 0
    assert list(rep.events.action) == ["kept", "reassigned"]
    assert _connected_clusters(net, out)


@pytest.mark.parametrize("big, small", [(17, 3), (89, 11), (10, 10), (8, 2)])
def test_split_below_90_percent(big, small):
    net, lab, big_ids, (piece,), c1, c2 = _piece_network(big, [small], [(2, 1)])
    out, rep = validate_clusters(net, lab)
    assert len(np.unique(out)) == 4 and rep.n_new_clusters == 1 and rep.n_reassigned == 0
    assert len(np.unique(out[piece])) == 1 and out[piece[0]] not in (out[big_ids[0]], out[c1[0]], out[c2[0]])


def test_split_with_tiny_piece_and_exact_10_percent_boundary():
    # pieces 11 (55 %) + 7 + 2 (exactly 10 %: a cluster) ... and 11 + 8 + 1 (5 %: reassigned)
    net, lab, big_ids, (p7, p2), c1, c2 = _piece_network(11, [7, 2], [(1, 0), (1, 3)])
    out, rep = validate_clusters(net, lab)
    assert len(np.unique(out)) == 5 and rep.n_new_clusters == 2
    net, lab, big_ids, (p8, p1), c1, c2 = _piece_network(11, [8, 1], [(1, 0), (1, 3)])
    out, rep = validate_clusters(net, lab)
    assert len(np.unique(out)) == 4 and rep.n_new_clusters == 1 and rep.n_reassigned == 1
    assert out[p1[0]] == out[c2[0]]  # three bonds to cluster 2 against one to cluster 1
    assert sorted(rep.events.action) == ["kept", "reassigned", "split"]


def test_ties_go_to_the_nearest_centroid_by_minimum_image():
    # piece bonded once to cluster 1 and once to cluster 2. Without periodic images cluster 1 is
    # nearer (5 vs 17 along x); through the periodic face cluster 2 is (3).
    L = 40.0
    net0, lab, big_ids, (piece,), c1, c2 = _piece_network(20, [1], [(1, 1)])
    pos = np.zeros((net0.n_particles, 3))
    pos[big_ids, 1] = 10.0 + np.arange(len(big_ids))  # far away along y
    pos[piece] = [17.0, 0.0, 0.0]
    pos[c1] = [[12.0, 0.0, dz] for dz in np.linspace(-0.5, 0.5, 5)]
    pos[c2] = [[-20.0, 0.0, dz] for dz in np.linspace(-0.5, 0.5, 5)]
    # same topology, with a frame
    for periodic, expected in (((True, True, True), c2), ((False, False, False), c1)):
        frame = gelnet.Frame(pos, np.full(len(pos), 0.1), gelnet.Box.cube(L, periodic=periodic))
        net = ContactNetwork.from_edges(net0.i, net0.j, frame=frame)
        out, _ = validate_clusters(net, lab)
        assert out[piece[0]] == out[expected[0]]
    # without a frame: the smaller label
    out, _ = validate_clusters(net0, lab)
    assert out[piece[0]] == out[c1[0]]


def test_random_labels_end_connected_and_idempotent(rng):
    g = nx.random_geometric_graph(300, 0.12, dim=3, seed=int(rng.integers(2**31)))
    e = np.array(g.edges())
    net = ContactNetwork.from_edges(e[:, 0], e[:, 1], n_particles=300)
    lab = rng.integers(0, 12, 300)
    lab[net.degree == 0] = -1
    out, rep = validate_clusters(net, lab)
    assert _connected_clusters(net, out)
    assert ((out < 0) == (lab < 0)).all()
    sizes = np.bincount(out[out >= 0])
    assert (np.diff(sizes) <= 0).all()  # relabelled by decreasing size
    again, rep2 = validate_clusters(net, out)
    np.testing.assert_array_equal(again, out)
    assert rep2.n_disconnected == 0


# ----------------------------------------------------------------------------- pipeline

_CHEAP = dict(walks_per_node=10, walk_length=40, dimensions=64, epochs=1, umap_epochs=100, n_init=2)


def test_pipeline_recovers_planted_clusters(rng, seed):
    sizes = [int(s) for s in rng.integers(50, 101, 3)]
    net, truth = planted_network(rng, sizes, [(0, 1, 1), (1, 2, 3)], extra_component=6, isolated=2)
    # the calibrated preset (gelnet analyze's default): the paper preset's UMAP n_neighbors = 12 over-splits these
    # blobs for some seeds (ARI 0.79 seen), as docs/clusters.md measures on the planted gels
    res = clusters(net, seed=seed, preset="calibrated")
    lcc = truth >= 0
    assert (res.labels[~lcc] == -1).all() and (res.labels[lcc] >= 0).all()
    np.testing.assert_array_equal(res.nodes, np.flatnonzero(lcc))
    assert adjusted_rand_score(truth[lcc], res.labels[lcc]) >= 0.9
    assert list(res.bic.k) == sorted(res.bic.k) and res.k_bic in set(res.bic.k)
    assert res.bic.set_index("k").bic[res.k_bic] == res.bic.bic.min()
    assert _connected_clusters(net, res.labels)
    if _same_partition(truth[lcc], res.labels[lcc]):
        assert bridge_table(net, res).counts == {"none": net.n_bonds - 4, "SB": 1, "MB": 3}
    df = res.to_dataframe()
    assert list(df.columns) == ["particle", "cluster", "in_lcc"] and len(df) == net.n_particles
    assert set(res.timings) >= {"walks", "word2vec", "umap", "gmm", "validation", "total"}


def test_one_seed_reproduces_the_pipeline_bit_for_bit(rng, seed):
    net, _ = planted_network(rng, [40, 50], [(0, 1, 2)], z=20.0)
    res = clusters(net, seed=seed, **_CHEAP)
    again = clusters(net, seed=seed, **_CHEAP)
    np.testing.assert_array_equal(again.labels, res.labels)
    np.testing.assert_array_equal(again.bic.to_numpy(), res.bic.to_numpy())
    assert again.params["seeds"] == res.params["seeds"] and again.bic_refit == res.bic_refit
    # the "fast" preset's k-search shortcuts (subsample, patience 1, loose tol) are reproducible too
    fast = dict(_CHEAP, search_sample=60, k_patience=1, search_tol=1e-2, umap_knn="exact")
    a1, a2 = clusters(net, seed=seed, **fast), clusters(net, seed=seed, **fast)
    np.testing.assert_array_equal(a1.labels, a2.labels)
    np.testing.assert_array_equal(a1.bic.to_numpy(), a2.bic.to_numpy())


def test_tiny_component_falls_back_to_one_cluster():
    net = ContactNetwork.from_edges(*np.triu_indices(5, 1), n_particles=7)
    res = clusters(net, seed=0)
    np.testing.assert_array_equal(res.labels, [0, 0, 0, 0, 0, -1, -1])
    assert res.k == 1 and len(res.bic) == 0 and "fewer than 20" in res.notes[0]
    empty = clusters(ContactNetwork.from_edges([], [], n_particles=3), seed=0)
    assert (empty.labels == -1).all() and empty.k == 0


def test_argument_validation():
    net = ContactNetwork.from_edges([0], [1])
    with pytest.raises(ValueError, match="'preset' parameter of clusters must be one of 'paper', 'fast', 'calibrated'"):
        clusters(net, preset="slow")
    with pytest.raises(ValueError, match="'k_search' parameter of clusters"):
        clusters(net, k_search="random")
    with pytest.raises(ValueError, match="'walks_per_node' parameter of clusters must be an int >= 1"):
        clusters(net, walks_per_node=0)
    with pytest.raises(ValueError, match="'umap_knn' parameter of clusters must be one of 'umap', 'exact'"):
        clusters(net, umap_knn="annoy")
    with pytest.raises(ValueError, match="'k_patience' parameter of clusters must be an int >= 1"):
        clusters(net, k_patience=0)
    with pytest.raises(ValueError, match="'labels' parameter of validate_clusters must have shape"):
        validate_clusters(net, [0, 0, 0])


@pytest.mark.slow
def test_paper_preset_recovers_planted_clusters_and_matches_exhaustive(rng, seed):
    sizes = [int(s) for s in rng.integers(50, 151, 4)]
    net, truth = planted_network(rng, sizes, [(0, 1, 1), (1, 2, 4), (2, 3, 1), (3, 0, 2)])
    res = clusters(net, seed=seed)
    assert adjusted_rand_score(truth, res.labels) >= 0.9
    ex = clusters(net, seed=seed, k_search="exhaustive", k_max=30)
    assert ex.k_bic == res.k_bic
    np.testing.assert_array_equal(ex.labels, res.labels)


@pytest.mark.slow
def test_reproducible_across_processes(tmp_path, seed):
    """Bit for bit across interpreter runs with different hash seeds (gensim with workers=1)."""
    import subprocess
    import sys

    code = (
        "import numpy as np, networkx as nx, gelnet\n"
        "i, j = np.array(nx.barbell_graph(40, 3).edges()).T\n"
        "net = gelnet.topology.ContactNetwork.from_edges(i, j)\n"
        f"r = gelnet.topology.clusters(net, seed={seed}, preset='fast')\n"
        "print(r.labels.tolist(), r.bic.bic.tolist())\n"
    )
    outs = []
    for h in ("1", "2"):
        env = dict(__import__("os").environ, PYTHONHASHSEED=h)
        outs.append(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout)
    assert outs[0] == outs[1]


# ----------------------------------------------------------------------------- consensus, cross-check, criteria


def test_partition_agreement_is_the_jaccard_of_the_two_clusters(rng):
    from gelnet.topology import partition_agreement

    a = rng.integers(0, 4, 60)
    b = rng.integers(0, 5, 60)
    b[:3] = -1
    got = partition_agreement(a, b)
    for p in range(60):
        if b[p] < 0:
            assert np.isnan(got[p])
            continue
        A = set(np.flatnonzero((a == a[p]) & (b >= 0)))
        B = set(np.flatnonzero(b == b[p]))
        assert got[p] == pytest.approx(len(A & B) / len(A | B))
    np.testing.assert_array_equal(partition_agreement(a, a + 7), np.ones(60))  # a relabelling agrees fully


def test_consensus_of_several_seeds(rng, seed):
    net, truth = planted_network(rng, [40, 50, 45], [(0, 1, 1), (1, 2, 2)], z=20.0, isolated=2)
    res = clusters(net, seed=seed, n_seeds=3, **_CHEAP)
    lcc = truth >= 0
    assert res.runs.shape == (3, net.n_particles) and res.seed_ari.shape == (3, 3)
    # the consensus is the medoid run, and each run is the one-seed pipeline with its own seeds
    best = res.params["consensus_run"]
    np.testing.assert_array_equal(res.labels, res.runs[best])
    means = (res.seed_ari.sum(1) - 1) / 2
    assert means[best] == means.max()
    for r in range(3):
        assert res.seed_ari[r, r] == 1.0
        for t in range(3):
            assert res.seed_ari[r, t] == pytest.approx(adjusted_rand_score(res.runs[r][lcc], res.runs[t][lcc]))
    one = clusters(net, seed=seed, **_CHEAP)
    np.testing.assert_array_equal(one.labels, res.runs[0])  # seed -> first run: the one-seed result
    assert one.agreement is None and one.bridge_agreement is None and np.isnan(one.seed_agreement)
    # per-bond agreement by hand: fraction of the other runs agreeing on "bridge or not"
    br = [(r[net.i] != r[net.j]) for r in res.runs]
    others = [t for t in range(3) if t != best]
    expect = np.mean([br[t] == br[best] for t in others], axis=0)
    np.testing.assert_allclose(res.bridge_agreement, expect)
    assert np.isnan(res.agreement[~lcc]).all() and ((res.agreement[lcc] > 0) & (res.agreement[lcc] <= 1)).all()
    # bond_table takes the confidence from a multi-seed result
    from gelnet.topology import bond_table

    t = bond_table(net, classes=("bridges",), labels=res)
    np.testing.assert_allclose(t["bridge_confidence"], res.bridge_agreement)
    assert bond_table(net, classes=("bridges",), labels=res.labels)["bridge_confidence"].isna().all()


def test_seeds_in_worker_processes_give_the_serial_result(rng, seed):
    net, _ = planted_network(rng, [40, 50], [(0, 1, 1)], z=20.0)
    opts = dict(_CHEAP, walks_per_node=4, walk_length=20, umap_epochs=30)
    serial = clusters(net, seed=seed, n_seeds=3, **opts)
    par = clusters(net, seed=seed, n_seeds=3, n_jobs=2, **opts)
    np.testing.assert_array_equal(par.runs, serial.runs)
    np.testing.assert_array_equal(par.labels, serial.labels)
    np.testing.assert_array_equal(par.seed_ari, serial.seed_ari)
    assert par.params["all_seeds"] == serial.params["all_seeds"]
    lei = clusters(net, seed=seed, n_seeds=2, n_jobs=2, method="leiden")
    np.testing.assert_array_equal(lei.runs, clusters(net, seed=seed, n_seeds=2, method="leiden").runs)
    with pytest.raises(InvalidInputError, match="n_jobs"):
        clusters(net, seed=seed, n_seeds=2, n_jobs=0)


@pytest.mark.parametrize("method", ["leiden", "louvain"])
def test_modularity_cross_check_recovers_planted_clusters(rng, seed, method):
    import networkx as nx

    from gelnet.topology import modularity_communities

    net, truth = planted_network(rng, [60, 80, 70], [(0, 1, 1), (1, 2, 3)], z=10.0, extra_component=5)
    res = clusters(net, seed=seed, method=method)
    lcc = truth >= 0
    assert (res.labels[~lcc] == -1).all()
    assert adjusted_rand_score(truth[lcc], res.labels[lcc]) >= 0.9
    assert len(res.bic) == 0 and res.params["method"] == method and _connected_clusters(net, res.labels)
    again = clusters(net, seed=seed, method=method)
    np.testing.assert_array_equal(again.labels, res.labels)  # deterministic for a seed
    # the communities maximise modularity: at least the planted partition's (networkx's modularity as reference)
    sub = net.subnetwork(lcc[net.i])
    lab = modularity_communities(sub, method=method, seed=1)
    g = nx.Graph(list(zip(sub.i.tolist(), sub.j.tolist())))
    q = nx.community.modularity(g, [set(np.flatnonzero((lab == c) & lcc).tolist()) for c in np.unique(lab[lcc])])
    q_true = nx.community.modularity(g, [set(np.flatnonzero(truth == c).tolist()) for c in range(3)])
    assert q >= q_true - 1e-9


def test_criteria_bic_bic_k_and_icl_by_hand(rng):
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    X = np.concatenate([rng.normal(c, 0.3, size=(60, 2)) for c in ((0, 0), (3, 0), (0, 3))])
    out = {}
    for crit in ("bic", "bic-k", "icl"):
        _, k, table, _, _ = gaussian_mixture_bic(X, seed=1, k_search="exhaustive", k_max=6, criterion=crit)
        out[crit] = table.set_index("k").bic
        assert k == 3 if crit != "bic-k" else k >= 3
    from gelnet.topology._clusters import _k_seed

    base = int(np.random.default_rng(1).integers(0, 2**31 - 1))
    for k in (1, 3, 5):
        with np.errstate(under="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm = GaussianMixture(k, covariance_type="full", random_state=_k_seed(base, k)).fit(X)
        with np.errstate(under="ignore"):
            ll = gm.score(X) * len(X)
            bic_k = gm.bic(X)
        assert out["bic"][k] == pytest.approx(bic_k, rel=1e-12)
        assert out["bic-k"][k] == pytest.approx(-2 * ll + k * np.log(len(X)), rel=1e-9)
        with np.errstate(under="ignore"):  # memberships ~1e-300 times their log underflow (to 0, as gelnet's)
            t = gm.predict_proba(X)
            ent = -np.sum(t * np.log(np.clip(t, 1e-300, None)))
        assert out["icl"][k] == pytest.approx(bic_k + 2 * ent, rel=1e-9)


def _modularity(net, labels, gamma=1.0):
    import networkx as nx

    g = net.to_networkx()
    comms = [set(np.flatnonzero(labels == c).tolist()) for c in np.unique(labels)]
    return nx.community.modularity(g, comms, resolution=gamma)


def test_merge_clusters_joins_the_pieces_of_a_blob_not_the_blobs(rng):
    from gelnet.topology import merge_clusters

    net, truth = planted_network(rng, [60, 70, 80], [(0, 1, 1), (1, 2, 3)], z=10.0)
    # cut every planted cluster into random connected-ish pieces: give each particle the label of one of 4 seeds
    pieces = truth * 4 + rng.integers(0, 4, len(truth))
    merged = merge_clusters(net, pieces)
    assert adjusted_rand_score(truth, merged) == 1.0
    # greedy: no merge of two adjacent clusters of the result gains modularity (networkx as reference)
    q = _modularity(net, merged)
    for a, b in {(min(x, y), max(x, y)) for x, y in zip(merged[net.i], merged[net.j]) if x != y}:
        trial = np.where(merged == b, a, merged)
        assert _modularity(net, trial) <= q + 1e-12
    # resolution: a larger gamma keeps more clusters; labels below 0 are left alone
    lab = pieces.copy()
    lab[:5] = -1
    out = merge_clusters(net, lab, resolution=50.0)
    assert (out[:5] == -1).all() and out.max() + 1 >= 3


def _copies(net, labels, n):
    """``n`` disjoint copies of a network and its labels (labels offset per copy)."""
    k = int(labels.max()) + 1
    i = np.concatenate([net.i + c * net.n_particles for c in range(n)])
    j = np.concatenate([net.j + c * net.n_particles for c in range(n)])
    return (ContactNetwork.from_edges(i, j, n_particles=n * net.n_particles),
            np.concatenate([labels + c * k for c in range(n)]))


def test_merge_with_reference_bonds_does_not_depend_on_the_system_size(rng):
    """Plain modularity joins two blobs once the system around them is large enough (its resolution limit); the
    size-free criterion (reference_bonds = M: merge while e_ab > d_a d_b / 2M) decides the same in any system."""
    from gelnet.topology import merge_clusters

    net, truth = planted_network(rng, [60, 60], [(0, 1, 4)], z=10.0)
    pieces = truth * 3 + rng.integers(0, 3, len(truth))
    d = np.bincount(truth[np.concatenate([net.i, net.j])])
    M = 0.8 * d[0] * d[1] / (2 * 4)          # 4 junction bonds < d_a d_b / 2M: the blobs stay apart
    small = merge_clusters(net, pieces, reference_bonds=M)
    assert adjusted_rand_score(truth, small) == 1.0
    assert merge_clusters(net, pieces, resolution=net.n_bonds / M).tolist() == small.tolist()  # the same criterion
    for n in (4, 30):
        big_net, big_pieces = _copies(net, pieces, n)
        out = merge_clusters(big_net, big_pieces, reference_bonds=M)
        ref = np.concatenate([truth + 2 * c for c in range(n)])
        assert adjusted_rand_score(ref, out) == 1.0                      # every copy: two blobs
        # greedy end point by the criterion itself: no bonded pair of clusters left with e_ab > d_a d_b / 2M
        dd = np.bincount(out[np.concatenate([big_net.i, big_net.j])])
        a, b = out[big_net.i], out[big_net.j]
        cross = a != b
        pairs, e = np.unique(np.stack([np.minimum(a, b), np.maximum(a, b)], 1)[cross], axis=0, return_counts=True)
        assert np.all(e <= dd[pairs[:, 0]] * dd[pairs[:, 1]] / (2 * M))
    # plain modularity (gelnet 0.1's merge, resolution 0.5) joins the two blobs of every copy in a system large enough
    # that its threshold 0.5 d_a d_b / 2m falls to half the 4 junction bonds
    assert adjusted_rand_score(truth, merge_clusters(net, pieces, resolution=0.5)) == 1.0
    n = int(np.ceil(0.5 * d[0] * d[1] / (2 * 2 * net.n_bonds)))
    big_net, big_pieces = _copies(net, pieces, n)
    assert merge_clusters(big_net, big_pieces, resolution=0.5).max() + 1 == n
    with pytest.raises(InvalidInputError, match="either 'resolution'.*or 'reference_bonds'"):
        merge_clusters(net, pieces, resolution=1.0, reference_bonds=M)
    with pytest.raises(InvalidInputError, match="reference_bonds"):
        merge_clusters(net, pieces, reference_bonds=-1.0)


def test_calibrated_preset_recovers_a_planted_rcp_tree(seed):
    """The calibrated preset on a planted family outside the benchmark's table (rcp blobs of 50-80 in a tree)."""
    from gelnet.topology import planted_gel, score_partition

    g = planted_gel("rcp", n_blobs=5, sizes=(50, 80), topology="tree", seed=seed)
    net = g.network()
    res = clusters(net, seed=seed, preset="calibrated")
    s = score_partition(g, res, net)
    assert s["ari"] >= 0.9, s
    assert s["spurious_per_1000"] <= 25.0, s
    assert res.params["merge"] and res.params["umap_neighbors"] == 60


def test_labels_must_be_integers():
    net = ContactNetwork.from_edges([0, 1, 3, 4, 2], [1, 2, 4, 5, 3], n_particles=6)
    with pytest.raises(InvalidInputError, match="'labels'.*must hold integers"):
        validate_clusters(net, [0, 0, np.nan, 1, 1, 1])
    with pytest.raises(InvalidInputError, match="'labels'.*must hold integers"):
        gelnet.topology.bridges(net, [0, 0, 0.5, 1, 1, 1])


def test_settings_checked_on_a_tiny_component():
    net = ContactNetwork.from_edges([0, 1], [1, 2])  # below MIN_NODES: the mixtures never run
    with pytest.raises(InvalidInputError, match="'k_max' parameter of clusters"):
        clusters(net, seed=0, k_max="abc")
