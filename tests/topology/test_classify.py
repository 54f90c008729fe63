"""The bond table and its summaries against the functions they wrap and brute-force counting."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.errors import InvalidInputError
from gelnet.topology import (
    ContactNetwork,
    bipyramids,
    bond_table,
    class_composition,
    class_masks,
    class_overlaps,
    contact_network,
    edge_betweenness,
    tetrahedra,
    top_fraction,
)


def packed_frame(rng, n=300):
    """Bimodal spheres jittered on an FCC lattice (nearest neighbours 2.1 apart): many tetrahedra, SS/SL/LL bonds."""
    side = int(np.ceil((n / 4) ** (1 / 3)))
    cells = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 1, 3)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    a = 2.1 * np.sqrt(2)
    pos = ((cells + basis).reshape(-1, 3)[:n]) * a + rng.normal(scale=0.08, size=(n, 3))
    radii = np.where(rng.random(n) < 0.3, 1.05, 1.0)
    box = gelnet.Box.cube(side * a + 8, periodic=(False, False, False))
    return gelnet.Frame(pos, radii, box)


@pytest.fixture
def network(rng):
    return contact_network(packed_frame(rng), delta=0.3)


def test_columns_and_values_match_the_functions(network):
    t = bond_table(network)
    assert list(t.columns) == ["i", "j", "kind", "h", "in_tetrahedron", "in_bipyramid", "ebc", "high_ebc"]
    assert len(t) == network.n_bonds
    np.testing.assert_array_equal(t["i"], network.i)
    np.testing.assert_array_equal(t["j"], network.j)
    assert set(t["kind"].astype(str)) <= {"SS", "SL", "LL"}
    np.testing.assert_array_equal(t["in_tetrahedron"], tetrahedra(network).bond_mask)
    np.testing.assert_array_equal(t["in_bipyramid"], bipyramids(network).bond_mask)
    ebc = edge_betweenness(network, normalized="bonds")
    np.testing.assert_allclose(t["ebc"], ebc, rtol=1e-12)
    np.testing.assert_array_equal(t["high_ebc"], top_fraction(ebc, 0.1))
    assert t["high_ebc"].sum() == np.ceil(0.1 * len(t) - 1e-9)
    assert t.attrs["ebc_normalized"] == "bonds" and t.attrs["fraction"] == 0.1


def test_frame_input_and_network_keyword_agree(rng):
    frame = packed_frame(rng, 120)
    a = bond_table(frame, delta=0.3, classes=("tetrahedra", "ebc"), fraction=0.2)
    b = bond_table(network=contact_network(frame, delta=0.3), classes=("tetrahedra", "ebc"), fraction=0.2)
    pd.testing.assert_frame_equal(a, b)
    assert "in_bipyramid" not in a and a.attrs["delta"] == 0.3


def test_only_requested_classes(network):
    t = bond_table(network, classes=("ebc",), ebc_normalized="none")
    assert list(t.columns) == ["i", "j", "kind", "h", "ebc", "high_ebc"]
    np.testing.assert_allclose(t["ebc"], edge_betweenness(network), rtol=1e-12)
    assert list(bond_table(network, classes=()).columns) == ["i", "j", "kind", "h"]
    s = bond_table(network, classes="tetrahedra", seed=1)
    assert "in_tetrahedron" in s


def test_sampled_ebc_uses_seed(network):
    a = bond_table(network, classes=("ebc",), ebc_k=20, seed=5)
    np.testing.assert_allclose(a["ebc"], edge_betweenness(network, normalized="bonds", k=20, seed=5), rtol=1e-12)


def test_unknown_class_lists_valid_ones(network):
    with pytest.raises(InvalidInputError, match="'tetrahedra', 'bipyramids', 'ebc', 'bridges'"):
        bond_table(network, classes=("tetrahedra", "rigid"))
    with pytest.raises(InvalidInputError, match="needs a frame or a network"):
        bond_table()


def test_bridges_with_given_labels(network):
    labels = (network.frame.positions[:, 0] > np.median(network.frame.positions[:, 0])).astype(int)
    t = bond_table(network, classes=("bridges",), labels=labels)
    np.testing.assert_array_equal(t["cluster_i"], labels[network.i])
    np.testing.assert_array_equal(t["cluster_j"], labels[network.j])
    cross = labels[network.i] != labels[network.j]
    assert ((t["bridge"] != "none").to_numpy() == cross).all()
    # two clusters joined by several bonds: all MB
    assert set(t.loc[cross, "bridge"].astype(str)) == {"MB"}


def test_class_overlaps_brute_force(network, rng):
    t = bond_table(network, classes=("tetrahedra", "ebc"))
    t["bridge"] = pd.Categorical(rng.choice(["none", "SB", "MB"], len(t), p=[0.8, 0.1, 0.1]))
    masks = class_masks(t)
    assert set(masks) == {"all", "tetrahedra", "high_ebc", "SB", "MB", "bridges", "other"}
    np.testing.assert_array_equal(masks["other"], ~(t["in_tetrahedron"] | t["high_ebc"] | (t["bridge"] != "none")))
    ov = class_overlaps(t)
    assert len(ov) == len(masks) ** 2
    for _, row in ov.iterrows():
        a, b = masks[row["of"]], masks[row["in"]]
        assert row["n_of"] == a.sum() and row["n_both"] == (a & b).sum()
        if a.sum():
            assert row["fraction"] == pytest.approx((a & b).sum() / a.sum())
    x = ov.set_index(["of", "in"])["fraction"]
    assert x[("tetrahedra", "tetrahedra")] == 1.0
    # both directions: |A∩B| / |A| vs |A∩B| / |B|
    n_t, n_h = masks["tetrahedra"].sum(), masks["high_ebc"].sum()
    assert x[("high_ebc", "tetrahedra")] * n_h == pytest.approx(x[("tetrahedra", "high_ebc")] * n_t)


def test_class_composition_against_crosstab(network):
    t = bond_table(network, classes=("tetrahedra", "ebc"))
    comp = class_composition(t)
    masks = class_masks(t)
    for name, m in masks.items():
        sub = comp[comp["class"] == name]
        counts = t.loc[m, "kind"].astype(str).value_counts()
        for _, row in sub.iterrows():
            assert row["count"] == counts.get(row["kind"], 0)
        assert sub["fraction"].sum() == pytest.approx(1.0)
    custom = class_composition(t, {"first_half": np.arange(len(t)) < len(t) // 2})
    assert set(custom["class"]) == {"first_half"}
    with pytest.raises(InvalidInputError, match="bool masks"):
        class_composition(t, {"bad": np.ones(3, bool)})


def test_network_from_edges_without_frame():
    net = ContactNetwork.from_edges([0, 0, 0, 1, 1, 2, 3], [1, 2, 3, 2, 3, 3, 4])
    t = bond_table(net)
    assert t["in_tetrahedron"].tolist() == [True] * 6 + [False]
    assert t["high_ebc"].tolist() == [False] * 6 + [True]
    assert "step" not in t.attrs
