"""Planted gels: labels and junction bonds verified by construction, against brute-force distances and networkx."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

import gelnet
from gelnet.topology import contact_network, planted_gel, score_partition


def _brute_contacts(frame, delta):
    """Every pair within delta by O(N^2) minimum-image distances (independent of contact_network)."""
    p, r, L = frame.positions, frame.radii, frame.box.Lx
    d = p[:, None, :] - p[None, :, :]
    d -= L * np.rint(d / L)
    g = np.linalg.norm(d, axis=-1) - r[:, None] - r[None, :]
    i, j = np.nonzero(np.triu(g <= delta, 1))
    return set(zip(i.tolist(), j.tolist()))


CASES = [("fcc", False, "chain", "dense"), ("fcc", True, "tree", "dense"), ("rcp", False, "tree", "dense"),
         ("rcp", True, "chain", "dense"), ("gel", True, "tree", "dense"), ("gel", True, "chain", "bfs"),
         ("gel", True, "tree", "community")]


@pytest.mark.parametrize("kind,bimodal,topology,cut", CASES)
def test_junctions_are_exactly_the_contacts_between_blobs(kind, bimodal, topology, cut, seed):
    g = planted_gel(kind, n_blobs=5, sizes=(30, 70), bonds=(1, 4), bimodal=bimodal, topology=topology, gel_cut=cut,
                    seed=seed)
    f = g.frame
    assert f.box.is_periodic and len(g.labels) == f.n_particles
    assert ((f.positions >= -f.box.Lx / 2) & (f.positions < f.box.Lx / 2)).all()  # wrapped
    assert (30 <= g.sizes).all() and (g.sizes <= 70).all() and g.n_blobs == 5
    assert set(np.unique(f.radii)) <= ({1.0, 2.0} if bimodal or kind == "gel" else {1.0})
    brute = _brute_contacts(f, g.delta)
    inter = {(a, b) for a, b in brute if g.labels[a] != g.labels[b]}
    assert inter == set(zip(g.junctions.i.tolist(), g.junctions.j.tolist()))
    net = g.network()
    assert set(zip(net.i.tolist(), net.j.tolist())) == brute  # gelnet's contacts = brute force
    # per joined pair 1-4 bonds, SB iff exactly one; the blob graph is the planted chain / tree
    per = g.junctions.groupby(["blob_a", "blob_b"]).size()
    assert per.between(1, 4).all()
    assert ((g.junctions.n_bonds == 1) == (g.junctions.bridge == "SB")).all()
    bg = nx.Graph(list(per.index))
    assert bg.number_of_nodes() == 5 and nx.is_tree(bg)
    if topology == "chain":
        assert sorted(per.index) == [(b, b + 1) for b in range(4)]
    G = net.to_networkx()
    assert all(nx.is_connected(G.subgraph(np.flatnonzero(g.labels == c))) for c in range(5))
    assert nx.is_connected(G)
    # at least one bond crosses a periodic face somewhere in most gels; positions are consistent with the bonds
    assert np.all(net.h <= g.delta)


def test_blob_kinds_have_their_coordination():
    z = {}
    for kind, bim in (("fcc", False), ("rcp", False), ("gel", True)):
        g = planted_gel(kind, n_blobs=2, sizes=(150, 150), bonds=(1, 1), bimodal=bim, seed=5)
        net = g.network()
        deg = net.degree
        z[kind] = deg.mean()
        if kind == "fcc":
            assert deg.max() == 12  # touching FCC: 12 neighbours inside
    assert z["fcc"] > z["rcp"] > z["gel"] > 4.0


def test_same_seed_same_gel_and_score_of_the_truth(seed):
    a = planted_gel("rcp", n_blobs=3, sizes=(30, 40), seed=seed)
    b = planted_gel("rcp", n_blobs=3, sizes=(30, 40), seed=seed)
    np.testing.assert_array_equal(a.frame.positions, b.frame.positions)
    s = score_partition(a, a.labels)
    assert s == {"ari": 1.0, "k": 3, "junctions_right": 1.0, "junctions_found": 1.0, "spurious_per_1000": 0.0,
                 "bridge_fraction": len(a.junctions) / a.network().n_bonds}


def test_score_partition_against_sklearn_and_by_hand():
    g = planted_gel("fcc", n_blobs=3, sizes=(40, 40), bonds=(2, 2), seed=2)
    net = g.network()
    lab = g.labels.copy()
    lab[lab == 2] = 1  # merge blobs 1 and 2: their junctions are no bridges any more
    s = score_partition(g, lab, net)
    assert s["ari"] == pytest.approx(adjusted_rand_score(g.labels, lab))
    assert s["k"] == 2 and s["junctions_right"] == 0.5 and s["spurious_per_1000"] == 0.0
    split = g.labels.copy()
    first = np.flatnonzero(g.labels == 0)
    nbr = {int(v) for v in net.neighbors(first[0])} & set(first.tolist())
    split[first[0]] = 7  # one particle cut out of blob 0: its bonds to blob 0 are spurious bridges
    s = score_partition(g, split, net)
    assert s["spurious_per_1000"] == pytest.approx(1000 * len(nbr) / net.n_bonds)


def test_argument_validation():
    with pytest.raises(ValueError, match="'kind' parameter of planted_gel must be one of"):
        planted_gel("bcc")
    with pytest.raises(ValueError, match="'sizes' parameter of planted_gel"):
        planted_gel("fcc", sizes=(50, 10))
    with pytest.raises(ValueError, match="'bonds' parameter of planted_gel"):
        planted_gel("fcc", bonds=(0, 2))
    with pytest.raises(ValueError, match="'gel_cut' parameter of planted_gel must be one of"):
        planted_gel("gel", gel_cut="random")
    with pytest.raises(ValueError, match=r"no connected community of 400-500 particles.*Widen 'sizes'"):
        planted_gel("gel", gel_cut="community", sizes=(400, 500), seed=0)
    with pytest.raises(ValueError, match="'labels' parameter of score_partition"):
        score_partition(planted_gel("fcc", n_blobs=2, sizes=(20, 20), seed=0), np.zeros(3, int))
