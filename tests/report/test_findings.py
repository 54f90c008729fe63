"""The findings table: each finding against a direct computation on hand-made and analysed bond tables."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gelnet.report import FINDINGS, Run, finding_values, findings


def _run(rng, n=400, label="sys", sheared=True):
    kinds = rng.choice(["SS", "SL", "LL"], size=n, p=[0.7, 0.2, 0.1])
    bonds = pd.DataFrame({
        "i": np.arange(n), "j": np.arange(n) + 1, "kind": kinds,
        "in_tetrahedron": rng.random(n) < 0.6, "in_bipyramid": np.zeros(n, bool),
        "ebc": rng.random(n), "bridge": pd.Categorical(rng.choice(["none", "SB", "MB"], n, p=[0.85, 0.05, 0.1]),
                                                      categories=["none", "SB", "MB"]),
        "G_A": rng.random(n), "G_NA": rng.random(n),
    })
    bonds["high_ebc"] = bonds["ebc"] >= np.quantile(bonds["ebc"], 0.9)
    tables = {"bonds": bonds}
    summary = {"yielding": {"overshoot": {"found": True, "strain": 0.25}}}
    if sheared:
        strain = np.linspace(0, 1, 5)
        rows = []
        for k, g in enumerate(strain):
            for c, nb in (("all", n), ("SB", 20), ("MB", 40), ("high_ebc", 40), ("other", 200)):
                rows.append({"frame": k, "strain": g, "class": c, "n_bonds": nb, "n_broken": int(nb * g * 0.5),
                             "fraction_broken": int(nb * g * 0.5) / nb})
        tables["survival"] = pd.DataFrame(rows)
        tables["d2min"] = pd.DataFrame({"frame": [4] * 4, "strain": [1.0] * 4, "class": ["all", "SB", "high_ebc", "other"],
                                        "mean": [1.0, 3.0, 2.0, 1.5]})
    return Run(label, summary, tables)


def test_values_against_direct_computation(rng):
    r = _run(rng)
    t = r.tables["bonds"]
    v = finding_values(r)
    tet, hi = t["in_tetrahedron"].to_numpy(), t["high_ebc"].to_numpy()
    br = t["bridge"].astype(str).to_numpy()
    sb, bridges = br == "SB", br != "none"
    other = ~(tet | hi | bridges)
    large = t["kind"].isin(["SL", "LL"]).to_numpy()
    assert v["tetrahedra_fraction"] == pytest.approx(tet.mean())
    assert v["bridge_fraction"] == pytest.approx(bridges.mean())
    assert v["tetrahedra_in_high_ebc"] == pytest.approx(hi[tet].mean())
    assert v["high_ebc_in_tetrahedra"] == pytest.approx(tet[hi].mean())
    assert v["sb_in_high_ebc"] == pytest.approx(hi[sb].mean())
    assert v["high_ebc_in_bridges"] == pytest.approx(bridges[hi].mean())
    assert v["large_share_high_ebc"] == pytest.approx(large[hi].mean())
    ga = t["G_A"].to_numpy()
    assert v["GA_sb_over_tet"] == pytest.approx(ga[sb].mean() / ga[tet].mean())
    ss = t["kind"].to_numpy() == "SS"
    assert v["GA_sb_over_tet_SS"] == pytest.approx(ga[sb & ss].mean() / ga[tet & ss].mean())
    # AUC by brute force over all pairs (ties half)
    e = t["ebc"].to_numpy()
    a, b = e[sb][:, None], e[other][None, :]
    assert v["ebc_sb_over_other"] == pytest.approx(((a > b) + 0.5 * (a == b)).mean())
    # yielding: pooled final fractions, broken at the overshoot (strain 0.25 -> the frame at 0.25), D2min ratios
    assert v["broken_bridges"] == pytest.approx((int(20 * 0.5) + int(40 * 0.5)) / 60)
    assert v["broken_before_overshoot"] == pytest.approx(int(400 * 0.25 * 0.5) / 400)
    assert v["d2min_sb_over_other"] == pytest.approx(2.0) and v["d2min_high_ebc_over_other"] == pytest.approx(4 / 3)


def test_table_mean_spread_and_verdicts(rng):
    seeds = [_run(rng, label="a"), _run(rng, label="a")]
    mono = _run(rng, label="mono", sheared=False)
    mono.tables["bonds"]["kind"] = "SS"
    df = findings({"bimodal": seeds, "mono": [mono]})
    assert set(df["system"]) == {"bimodal", "mono"} and len(df) == 2 * len(FINDINGS)
    both = [finding_values(s)["tetrahedra_fraction"] for s in seeds]
    row = df[(df["system"] == "bimodal") & (df["key"] == "tetrahedra_fraction")].iloc[0]
    assert row["mean"] == pytest.approx(np.mean(both)) and row["std"] == pytest.approx(np.std(both)) and row["n"] == 2
    assert row["verdict"] == ("agrees" if 0.5 <= row["mean"] <= 0.7 else "differs")
    m = df[df["system"] == "mono"].set_index("key")
    # no large particles and no yielding tables: those rows are n/a, not zero
    assert m.loc["large_share_all", "verdict"] == "no data" and m.loc["broken_other", "verdict"] == "no data"
    assert m.loc["large_share_tetrahedra", "verdict"] == "no data"
    # the paper states Figs. 1b-c, 2, 3, 4 for its bimodal gel only: measured on a monomodal one, no verdict
    for key in ("tetrahedra_fraction", "bridge_fraction", "GA_sb_over_tet", "high_ebc_in_bridges"):
        assert m.loc[key, "verdict"] == "bimodal only" and np.isfinite(m.loc[key, "mean"]), key
    for key in ("sb_in_high_ebc", "ebc_sb_over_other", "tetrahedra_in_high_ebc"):  # Fig. 1e-f: all systems
        assert m.loc[key, "verdict"] in ("agrees", "differs"), key
    b = df[df["system"] == "bimodal"].set_index("key")
    assert set(b.loc[[f.key for f in FINDINGS if f.scope == "bimodal" and f.check], "verdict"]) <= {"agrees", "differs"}
    assert df[(df["system"] == "bimodal") & (df["key"] == "GA_sb_over_tet_SS")]["verdict"].item() == "shown"


def test_a_large_monomodal_system_has_no_large_share(rng):
    """All-LL bonds (the paper's large monomodal gel): the large-particle share is not 1.0 but undefined."""
    from gelnet.report import is_bimodal

    big = _run(rng, label="large")
    big.tables["bonds"]["kind"] = "LL"
    v = finding_values(big)
    assert not is_bimodal(big) and all(np.isnan(v[k]) for k in v if k.startswith("large_share"))
    assert is_bimodal(_run(rng))
    two = _run(rng)
    two.tables["bonds"]["kind"] = np.where(np.arange(len(two.tables["bonds"])) % 2, "SS", "LL")
    assert is_bimodal(two)  # SS and LL without SL bonds: still two sizes


def test_missing_classes_are_na(rng):
    r = _run(rng, sheared=False)
    r.tables["bonds"] = r.tables["bonds"].drop(columns=["bridge"])
    v = finding_values(r)
    assert np.isnan(v["bridge_fraction"]) and np.isfinite(v["tetrahedra_fraction"])


def test_louvain_control_has_the_gmm_k_and_the_same_bridge_rule():
    # two 4-cliques joined by one bond: Louvain at k = 2 cuts exactly that bond, an SB bridge
    import networkx as nx

    g = nx.barbell_graph(4, 0)
    i, j = zip(*sorted(tuple(sorted(e)) for e in g.edges()))
    bonds = pd.DataFrame({"i": i, "j": j, "kind": "SS", "in_tetrahedron": False,
                          "bridge": pd.Categorical(["none"] * len(i), categories=["none", "SB", "MB"])})
    bonds["high_ebc"] = (bonds["i"] == 3) & (bonds["j"] == 4)
    r = Run("barbell", {"clusters": {"k": 2}}, {"bonds": bonds})
    v = finding_values(r)
    assert v["louvain_bridge_fraction"] == pytest.approx(1 / len(bonds))
    assert v["louvain_bridges_in_high_ebc"] == 1.0 and v["louvain_high_ebc_in_bridges"] == 1.0



def test_louvain_control_is_kept_in_the_cache(rng, tmp_path, monkeypatch):
    """The Louvain partitions (most of the table's time) come back from the cache: same values, no recomputation."""
    import gelnet.report._findings as F

    runs = [_run(rng, label="a") for _ in range(2)]
    for r in runs:
        r.summary["clusters"] = {"k": 20}
    cold = findings({"a": runs}, cache=tmp_path / "c")
    assert any((tmp_path / "c").iterdir())
    monkeypatch.setattr(F, "_louvain_at_k", lambda *a, **k: pytest.fail("recomputed despite the cache"))
    warm = findings({"a": runs}, cache=tmp_path / "c")
    pd.testing.assert_frame_equal(cold, warm)
    assert np.isfinite(warm.set_index("key").loc["louvain_bridge_fraction", "mean"])
    with pytest.raises(pytest.fail.Exception):  # cache=False recomputes
        findings({"a": runs}, cache=False)

# ---------------------------------------------------------------- the shipped sheared trajectory (issue 14)
SHEARED = Path(__file__).resolve().parents[1] / "data" / "demo_sheared.gsd"


@pytest.fixture(scope="module")
def sheared_analysis():
    import gelnet

    # no scene.toml beside the file: the shear's bond-break threshold 3/kappa (kappa a = 10) is given explicitly
    return gelnet.analyze(str(SHEARED), frame=0, reference=0, mechanics=False, seed=0, cache=False,
                          cluster_options={"preset": "fast"}, yield_threshold=0.3)


def test_yielding_rows_on_the_shipped_sheared_trajectory(sheared_analysis):
    """The demo gel sheared with the reduced scenes' protocol (tests/data/make_sheared.py): the findings' yielding
    rows against a brute-force count of broken bonds from the coordinates (numpy minimum image in each tilted box)."""
    import gsd.hoomd

    from gelnet import Box

    a = sheared_analysis
    v = finding_values(a)
    t = a.bond_table
    i, j = t["i"].to_numpy(), t["j"].to_numpy()
    with gsd.hoomd.open(SHEARED) as traj:
        frames = list(traj)
    radius = frames[0].particles.diameter.astype(float) / 2
    ever = np.zeros(len(t), bool)
    for fr in frames:
        lx, ly, lz, xy = (float(x) for x in fr.configuration.box[:4])
        box = Box(lx, ly, lz, xy=xy)
        d = box.minimum_image(fr.particles.position[i].astype(float) - fr.particles.position[j].astype(float))
        ever |= np.linalg.norm(d, axis=1) - radius[i] - radius[j] > 0.3
    br = t["bridge"].astype(str).to_numpy()
    bridges, hi, tet = br != "none", t["high_ebc"].to_numpy(bool), t["in_tetrahedron"].to_numpy(bool)
    other = ~(bridges | hi | tet | t["in_bipyramid"].to_numpy(bool))
    assert v["broken_bridges"] == pytest.approx(ever[bridges].mean(), abs=1e-12)
    assert v["broken_high_ebc"] == pytest.approx(ever[hi].mean(), abs=1e-12)
    assert v["broken_other"] == pytest.approx(ever[other].mean(), abs=1e-12)
    # the protocol yields like the paper: bridges and high-EBC bonds break more than the others
    assert v["broken_bridges"] > v["broken_other"] + 0.1 and v["broken_high_ebc"] > v["broken_other"] + 0.05
    assert 0.25 < v["broken_other"] < 0.5
    table = findings([a])
    assert {"broken_bridges", "broken_other", "d2min_sb_over_other"} <= set(table["key"] if "key" in table else table.index)
