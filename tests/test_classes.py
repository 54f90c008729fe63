"""One registry of bond classes: the same masks and the same "other" in topology, mechanics and yielding."""

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.classes import REGISTRY, class_names, table_masks
from gelnet.mechanics import Morse, shear_modulus
from gelnet.topology import class_masks, contact_network
from gelnet.yielding import resolve_classes


def _table(rng, n):
    return pd.DataFrame({
        "i": np.arange(n), "j": np.arange(n) + 1,
        "in_tetrahedron": rng.random(n) < 0.5,
        "in_bipyramid": np.zeros(n, dtype=bool),
        "high_ebc": rng.random(n) < 0.2,
        "bridge": pd.Categorical(rng.choice(["none", "SB", "MB"], size=n, p=[0.8, 0.1, 0.1]),
                                 categories=["none", "SB", "MB"]),
    })


def test_masks_by_hand(rng):
    t = _table(rng, 200)
    t.loc[t.index[:5], "in_bipyramid"] = True
    m = table_masks(t)
    assert list(m) == ["all", "tetrahedra", "bipyramids", "high_ebc", "SB", "MB", "bridges", "other"]
    br = t["bridge"].astype(str).to_numpy()
    np.testing.assert_array_equal(m["bridges"], (br == "SB") | (br == "MB"))
    other = ~(t["in_tetrahedron"].to_numpy() | t["in_bipyramid"].to_numpy() | t["high_ebc"].to_numpy()
              | (br != "none"))
    np.testing.assert_array_equal(m["other"], other)
    # rows reorders, names selects; "other" still means "in no registered class"
    rows = rng.permutation(200)
    sub = table_masks(t, rows=rows, names=("SB", "other"))
    assert list(sub) == ["SB", "other"]
    np.testing.assert_array_equal(sub["other"], other[rows])
    assert set(class_names()) >= set(m)
    assert len({c.name for c in REGISTRY}) == len(REGISTRY)


def test_only_present_columns():
    t = pd.DataFrame({"i": [0], "j": [1], "kind": ["SS"]})
    assert list(table_masks(t)) == ["all"]
    t["high_ebc"] = [True]
    assert list(table_masks(t)) == ["all", "high_ebc", "other"]


@pytest.mark.filterwarnings("ignore::gelnet.errors.ForceBalanceWarning")  # a grown gel, not a minimum: masks only
def test_one_meaning_of_other_everywhere(rng):
    # a small gel, its bond table, and the three consumers of class masks
    from analysis_data import small_gel

    frame = small_gel(200, seed=int(rng.integers(1000)))
    net = contact_network(frame, delta=0.05)
    table = gelnet.topology.bond_table(net, classes=("tetrahedra", "bipyramids", "ebc"))
    table["bridge"] = pd.Categorical(rng.choice(["none", "SB", "MB"], size=len(table), p=[0.8, 0.1, 0.1]),
                                     categories=["none", "SB", "MB"])
    topo = class_masks(table)
    yl = resolve_classes(table, net, "test")
    res = shear_modulus(frame, potential=Morse(), network=net)
    by = res.by_class(table, normalize=None).set_index("class")
    for name in ("tetrahedra", "high_ebc", "SB", "MB", "other"):
        np.testing.assert_array_equal(topo[name], yl[name])
        assert by.loc[name, "n_bonds"] == topo[name].sum()
    # a shuffled table gives the same per-bond masks (rows matched by i, j)
    shuffled = table.sample(frac=1.0, random_state=1)
    yl2 = resolve_classes(shuffled, net, "test")
    np.testing.assert_array_equal(yl2["other"], topo["other"])
    by2 = res.by_class(shuffled, normalize=None).set_index("class")
    assert by2.loc["other", "G_A_sum"] == pytest.approx(by.loc["other", "G_A_sum"])


def test_a_new_class_is_one_registry_line(monkeypatch):
    """docs/design.md's worked example: an LL class added by one BondClass line with ``derive`` reaches the bond
    table, the masks, "other" and the yielding class resolution, checked by hand on a bimodal lattice."""
    import gelnet.classes as C
    from gelnet.topology import bond_table

    ll = C.BondClass("LL", "is_LL", None, "large-large bonds", derive=lambda net: np.asarray(net.kind) == "LL")
    monkeypatch.setattr(C, "REGISTRY", C.REGISTRY + (ll,))
    pos = np.array([[x, y, z] for x in range(4) for y in range(4) for z in range(4)], float) * 2.0  # touching SC
    frame = gelnet.Frame(pos, np.ones(len(pos)), gelnet.Box(8, 8, 8),
                         typeid=(np.arange(len(pos)) % 3 == 0).astype(int), types=("S", "L"))
    t = bond_table(frame, classes=("tetrahedra",))
    kind = t["kind"].astype(str).to_numpy()
    assert "is_LL" in t and np.array_equal(t["is_LL"].to_numpy(), kind == "LL") and (kind == "LL").any()
    m = table_masks(t)
    assert np.array_equal(m["LL"], kind == "LL")
    assert np.array_equal(m["other"], ~(m["tetrahedra"] | m["LL"]))
    assert "LL" in class_names()
