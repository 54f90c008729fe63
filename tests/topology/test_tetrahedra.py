"""Tetrahedra (4-cliques) and pentagonal bipyramids against hand-built graphs, networkx and the python reference."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest

from gelnet.errors import InvalidInputError
from gelnet.topology import ContactNetwork, bipyramids, tetrahedra


def net_from(g: nx.Graph, n=None) -> ContactNetwork:
    edges = np.array(list(g.edges()), dtype=np.int64).reshape(-1, 2)
    return ContactNetwork.from_edges(edges[:, 0], edges[:, 1], n_particles=g.number_of_nodes() if n is None else n)


def bipyramid_graph(chords=()):
    ring = [(2 + k, 2 + (k + 1) % 5) for k in range(5)]
    spokes = [(a, 2 + k) for a in (0, 1) for k in range(5)]
    g = nx.Graph([(0, 1)] + spokes + ring + list(chords))
    return g


def nx_four_cliques(g):
    return sorted(tuple(sorted(c)) for c in nx.enumerate_all_cliques(g) if len(c) == 4)


_PATTERN = bipyramid_graph()


def nx_bipyramid_count(g, induced):
    gm = nx.algorithms.isomorphism.GraphMatcher(g, _PATTERN)
    it = gm.subgraph_isomorphisms_iter() if induced else gm.subgraph_monomorphisms_iter()
    n = sum(1 for _ in it)
    assert n % 20 == 0  # |Aut| of the bipyramid: D5 (10) x apex swap (2)
    return n // 20


def test_k4():
    t = tetrahedra(net_from(nx.complete_graph(4)))
    assert t.count == 1
    assert t.cliques.tolist() == [[0, 1, 2, 3]]
    assert t.bond_mask.all() and t.bond_mask.sum() == 6
    assert t.bond_count.tolist() == [1] * 6
    assert t.particle_count.tolist() == [1] * 4
    df = t.to_dataframe()
    assert list(df.columns) == ["clique", "p0", "p1", "p2", "p3"] and len(df) == 1


def test_k5_has_five_cliques_every_bond_in_three():
    t = tetrahedra(net_from(nx.complete_graph(5)))
    assert t.count == 5
    assert (t.bond_count == 3).all()


def test_octahedron_has_no_four_cliques():
    g = nx.octahedral_graph()
    t = tetrahedra(net_from(g))
    assert t.count == 0 and t.cliques.shape == (0, 4)
    assert not t.bond_mask.any()
    assert bipyramids(net_from(g)).count == 0


def test_hand_built_bipyramid():
    g = bipyramid_graph()
    net = net_from(g)
    assert net.n_bonds == 16
    bp = bipyramids(net)
    assert bp.count == 1
    assert bp.members.tolist() == [[0, 1, 2, 3, 4, 5, 6]]
    assert bp.bond_mask.all() and bp.bond_mask.sum() == 16
    assert sorted(bp.unit_bonds[0].tolist()) == list(range(16))
    t = tetrahedra(net)
    assert t.count == 5  # five tetrahedra sharing the axis
    assert t.bond_count[net.bond_id(0, 1)[0]] == 5
    assert nx_bipyramid_count(g, True) == 1


def test_ring_order_and_apexes_are_canonical(rng):
    # relabel the bipyramid at random: apexes come first (sorted), ring starts at its smallest member
    perm = rng.permutation(7)
    g = nx.relabel_nodes(bipyramid_graph(), {k: int(perm[k]) for k in range(7)})
    bp = bipyramids(net_from(g))
    row = bp.members[0]
    assert tuple(row[:2]) == tuple(sorted((perm[0], perm[1])))
    ring = row[2:].tolist()
    assert ring[0] == min(ring) and ring[1] < ring[4]
    for k in range(5):
        assert g.has_edge(ring[k], ring[(k + 1) % 5])
        assert g.has_edge(row[0], ring[k]) and g.has_edge(row[1], ring[k])


def test_bipyramid_with_a_chord_counts_only_when_not_induced():
    g = bipyramid_graph(chords=[(2, 4)])  # 7 nodes, 17 bonds
    net = net_from(g)
    assert bipyramids(net, induced=True).count == nx_bipyramid_count(g, True) == 0
    loose = bipyramids(net, induced=False)
    assert loose.count == nx_bipyramid_count(g, False) == 1
    assert loose.bond_mask.sum() == 16 and not loose.bond_mask[net.bond_id(2, 4)[0]]


def test_disjoint_union_adds_counts():
    parts = [nx.complete_graph(4), nx.octahedral_graph(), bipyramid_graph(), nx.complete_graph(5)]
    g = nx.disjoint_union_all(parts)
    net = net_from(g)
    t, bp = tetrahedra(net), bipyramids(net)
    assert t.count == 1 + 0 + 5 + 5
    assert bp.count == 1
    assert t.cliques.tolist() == [list(c) for c in nx_four_cliques(g)]


@pytest.mark.parametrize("n, p", [(30, 0.3), (40, 0.15), (25, 0.6)])
def test_random_graphs_against_networkx(seed, n, p):
    g = nx.gnp_random_graph(n, p, seed=seed)
    g.add_nodes_from(range(n + 3))  # isolated particles at the end
    net = net_from(g)
    for method in ("numba", "python"):
        t = tetrahedra(net, method=method)
        expected = nx_four_cliques(g)
        assert t.cliques.tolist() == [list(c) for c in expected]
        mask = np.zeros(net.n_bonds, bool)
        count = np.zeros(net.n_bonds, int)
        for c in expected:
            for a, b in itertools.combinations(c, 2):
                mask[net.bond_id(a, b)[0]] = True
                count[net.bond_id(a, b)[0]] += 1
        np.testing.assert_array_equal(t.bond_mask, mask)
        np.testing.assert_array_equal(t.bond_count, count)


@pytest.mark.parametrize("induced", [True, False])
def test_bipyramids_against_networkx_matcher(seed, induced):
    g = nx.gnp_random_graph(16, 0.55, seed=seed)
    net = net_from(g)
    bp = bipyramids(net, induced=induced)
    assert bp.count == nx_bipyramid_count(g, induced)
    ref = bipyramids(net, induced=induced, method="python")
    np.testing.assert_array_equal(bp.members, ref.members)
    np.testing.assert_array_equal(bp.bond_count, ref.bond_count)
    # every listed unit really is a bipyramid
    for row in bp.members:
        a, b, ring = row[0], row[1], row[2:]
        assert g.has_edge(a, b)
        assert all(g.has_edge(a, r) and g.has_edge(b, r) for r in ring)
        assert all(g.has_edge(ring[k], ring[(k + 1) % 5]) for k in range(5))
        if induced:
            assert g.subgraph(row.tolist()).number_of_edges() == 16


def _geometric_network(rng, n=300, box=6.0, cut=1.1):
    pts = rng.random((n, 3)) * box
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    i, j = np.nonzero(np.triu(d < cut, 1))
    return ContactNetwork.from_edges(i, j, n_particles=n)


def test_numba_matches_python_on_geometric_graphs(rng):
    net = _geometric_network(rng)
    a, b = tetrahedra(net), tetrahedra(net, method="python")
    assert a.count > 0
    np.testing.assert_array_equal(a.cliques, b.cliques)
    np.testing.assert_array_equal(a.bond_count, b.bond_count)
    for induced in (True, False):
        np.testing.assert_array_equal(
            bipyramids(net, induced=induced).members, bipyramids(net, induced=induced, method="python").members
        )


def test_permutation_invariance(rng):
    net = _geometric_network(rng, n=200)
    perm = rng.permutation(net.n_particles)
    net2 = ContactNetwork.from_edges(perm[net.i], perm[net.j], n_particles=net.n_particles)
    t1, t2 = tetrahedra(net), tetrahedra(net2)
    mapped = np.sort(perm[t1.cliques], axis=1)
    assert sorted(map(tuple, mapped.tolist())) == list(map(tuple, t2.cliques.tolist()))
    # per-bond membership follows the bonds
    ids = net2.bond_id(perm[net.i], perm[net.j])
    np.testing.assert_array_equal(t2.bond_count[ids], t1.bond_count)
    b1, b2 = bipyramids(net, induced=False), bipyramids(net2, induced=False)
    assert b1.count == b2.count
    np.testing.assert_array_equal(b2.bond_count[ids], b1.bond_count)


def test_empty_and_bad_input():
    net = ContactNetwork.from_edges([], [], n_particles=5)
    assert tetrahedra(net).count == 0 and bipyramids(net).count == 0
    with pytest.raises(InvalidInputError, match="ContactNetwork"):
        tetrahedra(nx.complete_graph(4))
    with pytest.raises(InvalidInputError, match="'method' parameter of tetrahedra"):
        tetrahedra(net, method="igraph")
    with pytest.raises(InvalidInputError, match="'induced'"):
        bipyramids(net, induced="yes")
