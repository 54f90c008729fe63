"""Random walks: numba vs pure-Python reference, thread invariance, and transition statistics."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from scipy import stats

import gelnet
from gelnet.topology import ContactNetwork, random_walks


def _random_graph(rng, n=60, m=180, isolated=3):
    g = nx.gnm_random_graph(n, m, seed=int(rng.integers(2**31)))
    e = np.array(g.edges())
    return ContactNetwork.from_edges(e[:, 0], e[:, 1], n_particles=n + isolated)


@pytest.mark.parametrize("pq", [(1.0, 1.0), (0.5, 2.0), (3.0, 0.3)])
def test_numba_equals_python_reference(seed, pq):
    rng = np.random.default_rng(seed)
    net = _random_graph(rng)
    kw = dict(walks_per_node=3, walk_length=15, p=pq[0], q=pq[1])
    a = random_walks(net, seed=seed, method="numba", **kw)
    b = random_walks(net, seed=seed, method="python", **kw)
    assert a.dtype == np.int64 and a.shape == (3 * int((net.degree > 0).sum()), 15)
    np.testing.assert_array_equal(a, b)


def test_identical_for_any_thread_count(seed):
    import numba

    net = _random_graph(np.random.default_rng(seed), n=200, m=700)
    ref = random_walks(net, seed=seed, p=0.7, q=1.8, workers=1)
    for w in range(2, numba.config.NUMBA_NUM_THREADS + 1):
        np.testing.assert_array_equal(random_walks(net, seed=seed, p=0.7, q=1.8, workers=w), ref)


def test_walks_follow_bonds_and_rounds_cover_nodes(seed):
    net = _random_graph(np.random.default_rng(seed))
    nodes = np.flatnonzero(net.degree > 0)
    w = random_walks(net, seed=seed, walks_per_node=4, walk_length=12, p=2.0, q=0.5)
    adj = net.to_scipy().toarray() > 0
    assert adj[w[:, :-1], w[:, 1:]].all()
    for r in range(4):  # each round starts once at every node, in a shuffled order
        np.testing.assert_array_equal(np.sort(w[r * len(nodes) : (r + 1) * len(nodes), 0]), nodes)


def test_isolated_start_is_padded():
    net = ContactNetwork.from_edges([0], [1], n_particles=3)
    w = random_walks(net, nodes=[2, 0], walks_per_node=1, walk_length=4, seed=0)
    np.testing.assert_array_equal(w[0], [2, -1, -1, -1])
    np.testing.assert_array_equal(w[1], [0, 1, 0, 1])


def test_same_seed_same_walks_other_seed_differs(seed):
    net = _random_graph(np.random.default_rng(seed))
    a = random_walks(net, seed=seed)
    np.testing.assert_array_equal(a, random_walks(net, seed=seed))
    assert not np.array_equal(a, random_walks(net, seed=seed + 1))


def _transition_chi2(net, walks, p, q):
    """Pool chi-square over every context (t, v) of the observed x counts vs alpha_pq weights."""
    g = net.to_networkx()
    t, v, x = walks[:, :-2].ravel(), walks[:, 1:-1].ravel(), walks[:, 2:].ravel()
    n = net.n_particles
    ctx = t * n + v
    chi2, dof = 0.0, 0
    for c in np.unique(ctx):
        tt, vv = divmod(int(c), n)
        nbrs = sorted(g[vv])
        # independent reference: distances from networkx
        w = np.array([1 / p if y == tt else (1.0 if g.has_edge(tt, y) else 1 / q) for y in nbrs])
        obs = np.array([np.sum((ctx == c) & (x == y)) for y in nbrs], dtype=float)
        exp = obs.sum() * w / w.sum()
        if exp.min() < 5 or len(nbrs) < 2:
            continue
        chi2 += float(np.sum((obs - exp) ** 2 / exp))
        dof += len(nbrs) - 1
    return chi2, dof


@pytest.mark.parametrize("pq", [(1.0, 1.0), (0.25, 4.0), (4.0, 0.25), (0.5, 0.5)])
def test_second_order_transitions_match_alpha_pq(seed, pq):
    # small graph with every distance class: triangles (d_tx = 1), squares (d_tx = 2), leaves
    g = nx.Graph([(0, 1), (1, 2), (2, 0), (2, 3), (3, 4), (4, 5), (5, 2), (3, 5), (1, 6), (6, 7), (7, 0), (4, 8)])
    e = np.array(g.edges())
    net = ContactNetwork.from_edges(e[:, 0], e[:, 1])
    walks = random_walks(net, walks_per_node=600, walk_length=30, p=pq[0], q=pq[1], seed=seed)
    chi2, dof = _transition_chi2(net, walks, *pq)
    assert dof > 20
    # generous, seed-robust: a false alarm once in 10^6 runs
    assert stats.chi2.sf(chi2, dof) > 1e-6, (chi2, dof)
    if pq != (1.0, 1.0):
        # and the test has power: the same walks are far from the first-order rule
        chi2_u, dof_u = _transition_chi2(net, walks, 1.0, 1.0)
        assert stats.chi2.sf(chi2_u, dof_u) < 1e-12


def test_validation_messages():
    net = ContactNetwork.from_edges([0], [1])
    with pytest.raises(gelnet.errors.InvalidInputError, match="'p' parameter of random_walks must be a finite float > 0"):
        random_walks(net, p=0)
    with pytest.raises(ValueError, match="'method' parameter of random_walks"):
        random_walks(net, method="fortran")
    with pytest.raises(ValueError, match="'nodes' parameter of random_walks"):
        random_walks(net, nodes=[5])
    with pytest.raises(ValueError, match="ContactNetwork"):
        random_walks(np.zeros((2, 2)))
