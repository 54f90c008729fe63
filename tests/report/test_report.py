"""gelnet.report: the data behind every figure, side-by-side comparison, HTML page and `gelnet report`."""

import matplotlib.image
import numpy as np
import pandas as pd
import pytest

from analysis_data import analyzed_dir
from gelnet.cli import main
from gelnet.report import (plot_clusters, plot_composition, plot_ebc_ccdf, plot_fabric, plot_moduli, plot_overlaps,
                           plot_yielding, render)


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    _, a, _ = analyzed_dir(tmp_path_factory, "bimodal", source="demo")   # the README demo's simulated gel
    _, b, _ = analyzed_dir(tmp_path_factory, "monomodal", n=250, large_fraction=0.0)
    return a, b


@pytest.fixture(scope="module")
def report(dirs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return render(list(dirs), out, labels=["bimodal", "monomodal"]), out


def test_every_figure_drawn_with_content(report):
    res, out = report
    assert set(res.figures) == {"fig1e_overlaps", "fig1f_ebc_ccdf", "fig2_composition", "fig3_moduli",
                                "fig4_yielding", "figS1_fabric", "clusters_bic"}
    assert res.missing == {}
    for name, path in res.figures.items():
        img = matplotlib.image.imread(path)
        assert img.shape[0] > 200 and img.shape[1] > 400
        assert img[..., :3].std() > 0.05, name  # not a blank canvas
        assert set(res.data[name]["system"]) == {"bimodal", "monomodal"}  # side by side
        assert (out / f"{name}.csv").is_file()
    page = res.html.read_text()
    for name in res.figures:
        assert f'src="{name}.png"' in page
    assert "bimodal" in page and "monomodal" in page


def test_overlaps_data(dirs):
    fig = plot_overlaps(dirs[0])
    d = fig.data
    b = pd.read_csv(dirs[0] / "bonds.csv")
    tet, hi = b["in_tetrahedron"].to_numpy(bool), b["high_ebc"].to_numpy(bool)
    row = d[(d["of"] == "high_ebc") & (d["in"] == "tetrahedra")].iloc[0]
    assert row["fraction"] == pytest.approx((tet & hi).sum() / hi.sum())
    row = d[(d["of"] == "tetrahedra") & (d["in"] == "high_ebc")].iloc[0]
    assert row["fraction"] == pytest.approx((tet & hi).sum() / tet.sum())
    ok = d["n_of"] > 0
    np.testing.assert_allclose(d.loc[ok, "fraction"], d.loc[ok, "n_both"] / d.loc[ok, "n_of"])


def test_ccdf_monotone_and_matches_bonds(dirs):
    d = plot_ebc_ccdf(list(dirs)).data
    for (system, cls), g in d.groupby(["system", "class"]):
        v, c = g["value"].to_numpy(), g["ccdf"].to_numpy()
        assert np.all(np.diff(v) > 0) and np.all(np.diff(c) <= 0)
        assert c[0] == pytest.approx(1.0) and c[-1] > 0
    b = pd.read_csv(dirs[0] / "bonds.csv")
    g = d[(d["system"] == d["system"].iloc[0]) & (d["class"] == "all")]
    x = np.sort(b["ebc"].to_numpy())
    for value, c in zip(g["value"].to_numpy()[::7], g["ccdf"].to_numpy()[::7]):
        assert c == pytest.approx((x >= value).mean())


def test_composition_bars_sum_to_one(dirs):
    d = plot_composition(list(dirs)).data
    np.testing.assert_allclose(d.groupby(["system", "class"])["fraction"].sum(), 1.0)
    systems = list(dict.fromkeys(d["system"]))
    mono = d[d["system"] == systems[1]]
    assert set(mono.loc[mono["count"] > 0, "kind"]) == {"SS"}  # monomodal gel: SS bonds only
    b = pd.read_csv(dirs[0] / "bonds.csv")
    bi = d[(d["system"] == systems[0]) & (d["class"] == "all")].set_index("kind")
    for kind, frac in b["kind"].value_counts(normalize=True).items():
        assert bi.loc[kind, "fraction"] == pytest.approx(frac)


def test_moduli_normalised_by_tetrahedra(dirs):
    d = plot_moduli(dirs[0]).data.set_index("class")
    b = pd.read_csv(dirs[0] / "bonds.csv")
    tet = b["in_tetrahedron"].to_numpy(bool)
    assert d.loc["tetrahedra", "G_A_rel"] == pytest.approx(1.0)
    for cls, col in (("high_ebc", "high_ebc"),):
        m = b[col].to_numpy(bool)
        assert d.loc[cls, "G_A_rel"] == pytest.approx(b["G_A"][m].mean() / b["G_A"][tet].mean())
        assert d.loc[cls, "G_NA_rel"] == pytest.approx(b["G_NA"][m].mean() / b["G_NA"][tet].mean())


def test_yielding_data(dirs):
    fig = plot_yielding(list(dirs))
    d = fig.data
    for (system, cls), g in d[d["quantity"] == "fraction_broken"].groupby(["system", "class"]):
        g = g.sort_values("strain")
        if g["value"].isna().all():  # a class with no bonds in this gel (e.g. no SB for some seeds): NaN, not 0
            continue
        assert np.all(np.diff(g["value"]) >= 0) and g["value"].between(0, 1).all()
        assert g["value"].iloc[0] == 0.0
    st = d[d["quantity"] == "stress"]
    assert len(st) and set(fig.data.attrs["overshoot"]) == set(d["system"])
    for system, o in fig.data.attrs["overshoot"].items():
        s = st[st["system"] == system]
        assert o == pytest.approx(s.loc[s["value"].idxmax(), "strain"], abs=0.05)
    d2 = d[d["quantity"] == "d2min"]
    assert (d2.groupby("system")["value"].max() > 0).all()


def test_fabric_data_against_brute_force(dirs):
    import gelnet

    d = plot_fabric(dirs[0]).data
    traj = dirs[0].parent / "sheared.gsd"
    f = gelnet.io.read_frame(traj, index=0)
    b = pd.read_csv(dirs[0] / "bonds.csv")
    v = f.box.minimum_image(f.positions[b["j"]] - f.positions[b["i"]])
    n = v / np.linalg.norm(v, axis=1)[:, None]
    a0 = d[(d["quantity"] == "a_xy") & (d["class"] == "all")].sort_values("strain")["value"].iloc[0]
    assert a0 == pytest.approx(7.5 * np.mean(n[:, 0] * n[:, 1]), abs=1e-9)
    bs = d[(d["quantity"] == "bond_strain") & (d["class"] == "all")].sort_values("strain")["value"]
    assert bs.iloc[0] == pytest.approx(0.0, abs=1e-12)


def test_missing_data_reported_not_faked(tmp_path):
    import gelnet

    from analysis_data import small_gel

    a = gelnet.analyze(small_gel(120, 3), classes=("tetrahedra", "ebc"), mechanics=False, cache=False)
    a.write(tmp_path / "run")
    res = render(tmp_path / "run", tmp_path / "rep")
    assert set(res.figures) == {"fig1e_overlaps", "fig1f_ebc_ccdf", "fig2_composition"}
    assert set(res.missing) == {"moduli", "yielding", "fabric", "clusters"}
    assert "modulus_by_class" in res.missing["moduli"]


def test_cli_report(dirs, tmp_path, capsys):
    assert main(["report", str(dirs[0]), str(dirs[1]), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert (tmp_path / "r" / "index.html").is_file()
    assert len(list((tmp_path / "r").glob("*.png"))) == 7
    assert capsys.readouterr().err == ""


def test_findings_table_on_the_analysed_demo_gel(report, dirs):
    # the findings table (issue 14) is on the page and in findings.csv, computed from the analysis' own bond table
    res, out = report
    table = pd.read_csv(out / "findings.csv")
    assert "Findings: the paper beside gelnet" in res.html.read_text()
    bonds = pd.read_csv(dirs[0] / "bonds.csv")
    bi = table[table["system"] == "bimodal"].set_index("key")
    tet, hi = bonds["in_tetrahedron"].to_numpy(bool), bonds["high_ebc"].to_numpy(bool)
    assert bi.loc["tetrahedra_fraction", "mean"] == pytest.approx(tet.mean())
    assert bi.loc["high_ebc_in_tetrahedra", "mean"] == pytest.approx(tet[hi].mean())
    large = bonds["kind"].isin(["SL", "LL"]).to_numpy()
    assert bi.loc["large_share_all", "mean"] == pytest.approx(large.mean())
    surv = pd.read_csv(dirs[0] / "survival.csv")
    last = surv[surv["frame"] == surv["frame"].max()].set_index("class")
    assert bi.loc["broken_other", "mean"] == pytest.approx(last.loc["other", "fraction_broken"])
    mono = table[table["system"] == "monomodal"].set_index("key")
    assert mono.loc["large_share_all", "verdict"] == "no data"
    assert set(table["verdict"]) <= {"agrees", "differs", "shown", "no data", "bimodal only"}
    assert "bimodal only" not in set(bi["verdict"]) and mono.loc["tetrahedra_fraction", "verdict"] == "bimodal only"


def test_clusters_figure_shows_the_bic_curve_preset_and_seed_agreement(tmp_path):
    import gelnet

    from analysis_data import FAST_CLUSTERS, small_gel

    a = gelnet.analyze(small_gel(150, 4), classes=("bridges",), mechanics=False, cache=False, seed=3,
                       cluster_options=dict(FAST_CLUSTERS, n_seeds=2))
    c = a.to_dict()["clusters"]
    assert c["preset"] == "fast" and c["method"] == "gmm" and c["n_seeds"] == 2
    assert 0.0 <= c["seed_agreement"] <= 1.0 + 1e-12
    conf = a.bond_table["bridge_confidence"]
    assert conf.between(0, 1).all()  # one LCC here: every bond has a confidence
    fig = plot_clusters(a)
    d = fig.data
    bic = d[d["quantity"] == "bic"]
    assert list(bic["k"]) == [int(k) for k, _ in c["bic"]] and bic["chosen"].sum() == 1
    assert int(bic.loc[bic["chosen"], "k"].iloc[0]) == c["k_bic"]
    bc = d[d["quantity"] == "bridge_confidence"]
    assert len(bc) == int((a.bond_table["bridge"] != "none").sum())
    assert "ARI between seeds" in fig.figure.axes[0].get_title()
