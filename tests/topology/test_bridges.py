"""Bridges between clusters: SB / MB against hand-made graphs and a brute-force loop."""

from __future__ import annotations

from collections import Counter

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from gelnet.topology import ContactNetwork, bridge_table, bridges


def _two_cliques(n_bridges, rng, n=8):
    g = nx.disjoint_union(nx.complete_graph(n), nx.complete_graph(n))
    a = rng.choice(n, n_bridges, replace=False)
    b = n + rng.choice(n, n_bridges, replace=False)
    g.add_edges_from(zip(a, b))
    e = np.array(g.edges())
    net = ContactNetwork.from_edges(e[:, 0], e[:, 1])
    labels = np.repeat([0, 1], n)
    return net, labels, set(zip(np.minimum(a, b), np.maximum(a, b)))


@pytest.mark.parametrize("n_bridges, expected", [(1, "SB"), (3, "MB")])
def test_two_clusters(rng, n_bridges, expected):
    net, labels, joining = _two_cliques(n_bridges, rng)
    b = bridge_table(net, labels)
    cls = np.asarray(b.bond_class)
    is_join = np.array([(int(i), int(j)) in joining for i, j in zip(net.i, net.j)])
    assert (cls[is_join] == expected).all() and (cls[~is_join] == "none").all()
    assert b.counts == {"none": net.n_bonds - n_bridges, "SB": n_bridges * (expected == "SB"), "MB": n_bridges * (expected == "MB")}
    assert b.n_pairs == 1 and b.fraction_single == (1.0 if expected == "SB" else 0.0)
    assert list(b.pairs.itertuples(index=False, name=None)) == [(0, 1, n_bridges, expected)]
    assert isinstance(bridges(net, labels), pd.Categorical)
    assert list(bridges(net, labels).categories) == ["none", "SB", "MB"]


def test_against_brute_force(rng):
    g = nx.gnm_random_graph(120, 400, seed=int(rng.integers(2**31)))
    e = np.array(g.edges())
    net = ContactNetwork.from_edges(e[:, 0], e[:, 1], n_particles=125)
    labels = rng.integers(-1, 15, net.n_particles)
    pair_count = Counter()
    for i, j in zip(net.i, net.j):
        a, b = labels[i], labels[j]
        if a >= 0 and b >= 0 and a != b:
            pair_count[(min(a, b), max(a, b))] += 1
    expect = []
    for i, j in zip(net.i, net.j):
        a, b = labels[i], labels[j]
        if a < 0 or b < 0 or a == b:
            expect.append("none")
        else:
            expect.append("SB" if pair_count[(min(a, b), max(a, b))] == 1 else "MB")
    res = bridge_table(net, labels)
    assert list(res.bond_class) == expect
    assert res.n_pairs == len(pair_count)
    assert res.fraction_single == pytest.approx(sum(v == 1 for v in pair_count.values()) / len(pair_count))
    assert dict(zip(zip(res.pairs.cluster_a, res.pairs.cluster_b), res.pairs.n_bonds)) == dict(pair_count)
    df = res.to_dataframe()
    assert list(df.columns) == ["bond", "cluster_i", "cluster_j", "bridge"]
    np.testing.assert_array_equal(df.cluster_i, labels[net.i])


def test_unlabelled_and_single_cluster():
    net = ContactNetwork.from_edges([0, 1, 2], [1, 2, 3])
    assert list(bridges(net, [-1, -1, 0, 1])) == ["none", "none", "SB"]
    b = bridge_table(net, [0, 0, 0, 0])
    assert b.n_pairs == 0 and np.isnan(b.fraction_single) and list(b.bond_class) == ["none"] * 3


def test_accepts_a_clusters_result_and_checks_shape():
    net = ContactNetwork.from_edges([0, 1], [1, 2])

    class Fake:
        labels = np.array([0, 0, 1])

    assert list(bridges(net, Fake())) == ["none", "SB"]
    with pytest.raises(ValueError, match="'labels' parameter of bridge_table must have shape"):
        bridges(net, [0, 1])
