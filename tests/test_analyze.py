"""gelnet.analyze and `gelnet analyze` end to end on a small sheared gel, checked against independent references."""

import dataclasses
import json
import time
import warnings

import gsd.hoomd
import networkx as nx
import numpy as np
import pandas as pd
import pytest

import gelnet
from analysis_data import FAST_CLUSTERS, SESSION_SEED, analyzed_dir, cache_dir, small_gel
from gelnet.cli import main

BOND_COLUMNS = ["i", "j", "kind", "h", "in_tetrahedron", "in_bipyramid", "ebc", "high_ebc", "cluster_i", "cluster_j",
                "bridge", "bridge_confidence", "G_A", "G_NA"]


@pytest.fixture(scope="module", params=["gelgen", "demo"])
def run(request, tmp_path_factory):
    """A sheared trajectory of a gel, analysed by `gelnet analyze` with every class and yielding:
    a 300-particle synthetic gel (gelgen) and the README demo's simulated 1990-particle gel."""
    return analyzed_dir(tmp_path_factory, "bimodal", source=request.param)


@pytest.fixture(scope="module")
def bonds(run):
    return pd.read_csv(run[1] / "bonds.csv")


def test_every_output_and_column_present(run, bonds):
    _, out, frame = run
    for name in ("bonds.csv", "bonds.parquet", "summary.json", "labels.gsd", "overlaps.csv", "composition.csv",
                 "ebc_ccdf.csv", "modulus_by_class.csv", "survival.csv", "d2min.csv", "fabric.csv", "bond_strain.csv",
                 "stress.csv"):
        assert (out / name).is_file(), name
    assert list(bonds.columns) == BOND_COLUMNS
    pq = pd.read_parquet(out / "bonds.parquet")
    assert list(pq.columns) == BOND_COLUMNS
    np.testing.assert_allclose(pq["ebc"], bonds["ebc"], rtol=1e-12)
    assert (pq["bridge"].astype(str).to_numpy() == bonds["bridge"].astype(str).to_numpy()).all()
    net = gelnet.topology.contact_network(frame, delta=0.05)
    np.testing.assert_array_equal(bonds["i"], net.i)
    np.testing.assert_array_equal(bonds["j"], net.j)


def test_classes_against_networkx(run, bonds):
    _, _, frame = run
    net = gelnet.topology.contact_network(frame, delta=0.05)
    G = nx.Graph()
    G.add_nodes_from(range(frame.n_particles))
    G.add_edges_from(zip(net.i.tolist(), net.j.tolist()))
    # exact EBC / n_bonds
    ref = nx.edge_betweenness_centrality(G, normalized=False)
    want = np.array([ref[(a, b)] if (a, b) in ref else ref[(b, a)] for a, b in zip(net.i, net.j)]) / net.n_bonds
    np.testing.assert_allclose(bonds["ebc"], want, rtol=1e-9, atol=1e-12)
    assert bonds["high_ebc"].sum() == int(np.ceil(0.1 * net.n_bonds - 1e-9))
    assert bonds.loc[bonds["high_ebc"], "ebc"].min() >= bonds.loc[~bonds["high_ebc"], "ebc"].max() - 1e-12
    # tetrahedra: bonds in some 4-clique
    in4 = set()
    for c in nx.enumerate_all_cliques(G):
        if len(c) == 4:
            in4 |= {tuple(sorted((a, b))) for a in c for b in c if a < b}
        elif len(c) > 4:
            break
    np.testing.assert_array_equal(bonds["in_tetrahedron"], [(a, b) in in4 for a, b in zip(net.i, net.j)])
    # bridges from the cluster labels: SB when a cluster pair shares exactly one bond
    ci, cj = bonds["cluster_i"].to_numpy(), bonds["cluster_j"].to_numpy()
    cross = (ci != cj) & (ci >= 0) & (cj >= 0)
    pairs = pd.Series(list(zip(np.minimum(ci, cj)[cross], np.maximum(ci, cj)[cross])))
    counts = pairs.map(pairs.value_counts())
    expect = np.full(len(bonds), "none", dtype=object)
    expect[np.flatnonzero(cross)] = np.where(counts.to_numpy() == 1, "SB", "MB")
    np.testing.assert_array_equal(bonds["bridge"].astype(str), expect)


def test_summary_and_modulus_consistent(run, bonds):
    _, out, frame = run
    s = json.loads((out / "summary.json").read_text())
    assert s["particles"] == frame.n_particles and s["bonds"] == len(bonds)
    assert s["classes"] == ["tetrahedra", "bipyramids", "ebc", "bridges"]
    assert s["unavailable"] == {}
    assert s["mean_coordination"] == pytest.approx(2 * len(bonds) / frame.n_particles)
    # per-bond columns sum to the totals; the totals equal an independent shear_modulus call
    with warnings.catch_warnings():  # the frames are thermal: shear_modulus says they are far from force balance
        warnings.simplefilter("ignore", gelnet.errors.ForceBalanceWarning)
        res = gelnet.mechanics.shear_modulus(frame, potential=gelnet.mechanics.Morse(),
                                             network=gelnet.topology.contact_network(frame, delta=0.05))
    assert s["modulus"]["G_A"] == pytest.approx(res.G_A, rel=1e-9)
    assert s["modulus"]["G_NA"] == pytest.approx(res.G_NA, rel=1e-6)
    assert bonds["G_A"].sum() == pytest.approx(res.G_A, rel=1e-9)
    mbc = pd.read_csv(out / "modulus_by_class.csv").set_index("class")
    tet = bonds["in_tetrahedron"].to_numpy(bool)
    assert mbc.loc["tetrahedra", "G_A_rel"] == pytest.approx(1.0)
    hi = bonds["high_ebc"].to_numpy(bool)
    assert mbc.loc["high_ebc", "G_A_rel"] == pytest.approx(bonds["G_A"][hi].mean() / bonds["G_A"][tet].mean())
    # Fig. 1e / Fig. 2 tables recomputed from the bond table
    ov = pd.read_csv(out / "overlaps.csv")
    row = ov[(ov["of"] == "high_ebc") & (ov["in"] == "tetrahedra")].iloc[0]
    assert row["fraction"] == pytest.approx((hi & tet).sum() / hi.sum())
    comp = pd.read_csv(out / "composition.csv")
    nonempty = comp.groupby("class")["count"].transform("sum") > 0
    sums = comp[nonempty].groupby("class")["fraction"].sum()
    np.testing.assert_allclose(sums, 1.0)
    assert comp[~nonempty]["fraction"].isna().all()
    # the yielding summary: the overshoot of g exp(-(g/0.2)^2) is at 0.2/sqrt(2)
    o = s["yielding"]["overshoot"]
    assert o["found"] and abs(o["strain"] - 0.2 / np.sqrt(2)) < 0.05


def test_bond_survival_brute_force(run, bonds):
    traj, out, frame = run
    surv = pd.read_csv(out / "survival.csv")
    i, j = bonds["i"].to_numpy(), bonds["j"].to_numpy()
    broken = np.zeros(len(i), dtype=bool)
    with gelnet.io.open(traj) as t:
        for k, f in enumerate(t):
            d = f.box.minimum_image(f.positions[j] - f.positions[i])
            gap = np.linalg.norm(d, axis=1) - f.radii[i] - f.radii[j]
            broken |= gap > 0.05
            got = surv[(surv["frame"] == k) & (surv["class"] == "all")]["fraction_broken"].item()
            assert got == pytest.approx(broken.mean())
            tet = bonds["in_tetrahedron"].to_numpy(bool)
            got_t = surv[(surv["frame"] == k) & (surv["class"] == "tetrahedra")]["fraction_broken"].item()
            assert got_t == pytest.approx(broken[tet].mean())


def test_labels_gsd_for_ovito(run, bonds):
    _, out, frame = run
    with gsd.hoomd.open(out / "labels.gsd") as fh:
        snap = fh[0]
        assert snap.particles.N == frame.n_particles
        assert snap.bonds.N == len(bonds)
        np.testing.assert_array_equal(np.sort(snap.bonds.group, axis=1), np.c_[bonds["i"], bonds["j"]])
        log = snap.log
    np.testing.assert_allclose(log["bonds/ebc"], bonds["ebc"], rtol=1e-6)
    np.testing.assert_array_equal(log["bonds/in_tetrahedron"].astype(bool), bonds["in_tetrahedron"])
    cl = log["particles/cluster"]
    np.testing.assert_array_equal(cl[bonds["i"]], bonds["cluster_i"])
    touch = np.zeros(frame.n_particles, bool)
    touch[bonds["i"][bonds["high_ebc"]]] = touch[bonds["j"][bonds["high_ebc"]]] = True
    np.testing.assert_array_equal(log["particles/in_high_ebc"].astype(bool), touch)


def test_cache_identical_and_fast(tmp_path_factory):
    frame = small_gel(300, SESSION_SEED)
    d = cache_dir(tmp_path_factory)
    opts = dict(classes=("tetrahedra", "ebc", "bridges"), seed=SESSION_SEED, cache=d, cluster_options=FAST_CLUSTERS)
    a = gelnet.analyze(frame, **opts)
    t0 = time.perf_counter()
    b = gelnet.analyze(frame, **opts)
    assert time.perf_counter() - t0 < 2.0
    assert b.cached == {"ebc": True, "clusters": True, "modulus": True}
    pd.testing.assert_frame_equal(a.bond_table, b.bond_table)
    assert a.to_dict()["modulus"] == b.to_dict()["modulus"]
    # the cache is keyed by parameters: another fraction reuses EBC, another delta does not
    c = gelnet.analyze(frame, classes=("ebc",), mechanics=False, fraction=0.2, cache=d)
    assert c.cached == {"ebc": True}
    e = gelnet.analyze(frame, classes=("ebc",), mechanics=False, delta=0.04, cache=d)
    assert e.cached == {"ebc": False}
    off = gelnet.analyze(frame, classes=("ebc",), mechanics=False, cache=False)
    np.testing.assert_array_equal(off.bond_table["ebc"], a.bond_table["ebc"])


def test_cached_clusters_follow_what_the_preset_means(tmp_path, monkeypatch):
    """A preset whose settings change (as the calibrated merge did) must not reuse labels cached under the old ones."""
    from gelnet.topology import _clusters

    frame = small_gel(300, SESSION_SEED)
    opts = dict(classes=("bridges",), mechanics=False, seed=SESSION_SEED, cache=tmp_path,
                cluster_options={"preset": "calibrated"})
    assert gelnet.analyze(frame, **opts).cached == {"clusters": False}
    assert gelnet.analyze(frame, **opts).cached == {"clusters": True}
    monkeypatch.setattr(_clusters, "MERGE_REFERENCE_BONDS", 3000.0)
    assert gelnet.analyze(frame, **opts).cached == {"clusters": False}
    monkeypatch.setitem(_clusters.PRESETS, "calibrated", dict(_clusters.PRESETS["calibrated"], umap_neighbors=30))
    assert gelnet.analyze(frame, **opts).cached == {"clusters": False}


def test_only_what_was_asked(tmp_path):
    a = gelnet.analyze(small_gel(120, SESSION_SEED), classes=("tetrahedra",), mechanics=False, cache=tmp_path)
    assert a.classes == ["tetrahedra"] and a.modulus is None and a.ebc_ccdf is None
    assert set(a.bond_table.columns) == {"i", "j", "kind", "h", "in_tetrahedron"}
    assert a.cached == {} and not list(tmp_path.glob("*.npz"))
    assert a.yielding == {}


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["analyze", "{tmp}/missing.gsd", "--out", "{tmp}/o"], "missing.gsd"),
        (["analyze", "{gsd}", "--out", "{tmp}/o", "--frame", "99"], "frame"),
        (["analyze", "{gsd}", "--out", "{tmp}/o", "--reference", "-99"], "reference"),
        (["analyze", "{gsd}", "--out", "{tmp}/o", "--classes", "tetrahedra,rigid"], "rigid"),
        (["analyze", "{gsd}", "--out", "{tmp}/o", "--cluster-options", "{nope"], "cluster-options"),
        (["report", "{tmp}/nothing", "--out", "{tmp}/r"], "nothing"),
        (["report", "{tmp}", "--out", "{tmp}/r"], "summary.json"),
    ],
)
def test_bad_inputs_one_line_nonzero(argv, needle, run, tmp_path, capsys):
    traj = run[0]
    argv = [a.replace("{gsd}", str(traj)).replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv + ["--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and err.startswith(f"gelnet {argv[0]}:")


def test_api_errors_are_typed(tmp_path):
    f = small_gel(60, 1)
    with pytest.raises(FileNotFoundError):
        gelnet.analyze(tmp_path / "nope.gsd")
    with pytest.raises(gelnet.errors.FrameIndexError, match="frame"):
        gelnet.analyze(f, frame=1, cache=False)
    with pytest.raises(gelnet.errors.InvalidInputError, match="rigid"):
        gelnet.analyze(f, classes=("rigid",), cache=False)
    with pytest.raises(gelnet.errors.InvalidInputError, match="cache"):
        gelnet.analyze(f, cache=3.5)


def test_quench_analyses_the_minimised_frame(tmp_path, rng):
    from gelnet.mechanics import Morse, minimize, shear_modulus

    gel = small_gel(200, SESSION_SEED)
    # a thermal-looking frame: jitter the gel so that it is off force balance
    frame = gel.replace(positions=gel.box.wrap(gel.positions + rng.normal(scale=0.01, size=gel.positions.shape)))
    a = gelnet.analyze(frame, classes=("tetrahedra",), quench=True, cache=tmp_path)
    # independent reference: quench by hand, then the modulus of that frame
    q = minimize(frame, potential=Morse(), eigenvalues=0).frame
    ref = shear_modulus(q, potential=Morse())
    assert a.modulus["G_A"] == pytest.approx(ref.G_A, rel=1e-8)
    assert a.modulus["G_NA"] == pytest.approx(ref.G_NA, rel=1e-6, abs=1e-9 * ref.G_A)
    net = gelnet.topology.contact_network(q, delta=0.05)
    np.testing.assert_array_equal(a.bond_table["i"], net.i)
    assert any("quenched" in n for n in a.notes)
    b = gelnet.analyze(frame, classes=("tetrahedra",), quench=True, cache=tmp_path)
    assert b.cached.get("quench") is True
    pd.testing.assert_frame_equal(a.bond_table, b.bond_table)


@pytest.mark.parametrize("shear_kappa", [10.0, None])
def test_yield_threshold_from_the_scene_beside_the_trajectory(tmp_path, shear_kappa):
    import gelnet.sim as gs

    from analysis_data import sheared_trajectory, small_gel

    traj = tmp_path / "trajectory.gsd"
    frame = small_gel(200, seed=3)
    sheared_trajectory(traj, frame, seed=3, n_frames=8, max_strain=1.5)
    options = dict(classes=("tetrahedra",), mechanics=False, reference=0, cache=False)
    # no scene: the contact delta
    bare = gelnet.analyze(traj, **options)
    assert bare.params["yield_threshold"] == 0.05
    assert any("threshold h > 0.05 (the contact delta" in n for n in bare.notes)
    # the scene that gelnet simulate writes beside its trajectory: its shear stage's kappa sets the range 3/kappa
    scene = gs.load_scene("paper-bimodal-reduced")
    shear = gs.Shear(strain=3.0, mason=5.9, kappa=shear_kappa)
    scene = dataclasses.replace(scene, protocol=dataclasses.replace(scene.protocol, shear=shear))
    scene.write(tmp_path / "scene.toml")
    a = gelnet.analyze(traj, **options)
    want = 3.0 / (10.0 if shear_kappa else scene.interactions.kappa)
    assert a.params["yield_threshold"] == pytest.approx(want)
    assert any(f"threshold h > {want:g}" in n for n in a.notes)
    # brute force: a reference bond is broken once its gap has exceeded the threshold in some frame
    net = a.network
    broken = np.zeros(net.n_bonds, dtype=bool)
    surv = a.yielding["survival"]
    with gelnet.io.open(traj) as t:
        for k, f in enumerate(t):
            d = f.box.minimum_image(f.positions[net.j] - f.positions[net.i])
            broken |= np.linalg.norm(d, axis=1) - f.radii[net.i] - f.radii[net.j] > want
            got = surv[(surv["frame"] == k) & (surv["class"] == "all")]["fraction_broken"].item()
            assert got == pytest.approx(broken.mean())
    # an explicit threshold wins
    assert gelnet.analyze(traj, yield_threshold=0.2, **options).params["yield_threshold"] == 0.2


def test_age_in_units_of_the_percolation_time(tmp_path):
    from helpers import lattice

    sc = lattice(3)
    scattered = sc.replace(positions=sc.positions * 1.5 % 10 - 5)
    frames = [f.replace(time=10.0 * k + 5.0) for k, f in enumerate([scattered, scattered, sc, sc, sc])]
    a = gelnet.analyze(frames, classes=("tetrahedra",), mechanics=False, cache=False, delta=0.01)
    # percolates at the third frame: 20 after the first (origin); analysed at the last frame, 40 after it
    assert a.age["percolation_time"] == 20.0 and a.age["age"] == 40.0 and a.age["age_over_percolation"] == 2.0
    assert a.to_dict()["age"]["age_over_percolation"] == 2.0
    young = gelnet.analyze(frames, frame=1, classes=("tetrahedra",), mechanics=False, cache=False, delta=0.01)
    assert young.age is None and any("does not percolate" in n for n in young.notes)
    assert gelnet.analyze(frames[2], classes=("tetrahedra",), mechanics=False, cache=False, delta=0.01).age is None


def test_age_of_a_trajectory_file_is_cached(tmp_path, monkeypatch):
    from helpers import lattice

    import gelnet.topology

    sc = lattice(3)
    scattered = sc.replace(positions=sc.positions * 1.5 % 10 - 5)
    frames = [f.replace(time=10.0 * k + 5.0) for k, f in enumerate([scattered, scattered, sc, sc, sc])]
    path = tmp_path / "gel.gsd"
    gelnet.io.write_gsd(path, frames)
    opts = dict(classes=("tetrahedra",), mechanics=False, cache=tmp_path / "cache", delta=0.01)
    first = gelnet.analyze(path, **opts)
    young = gelnet.analyze(path, frame=1, **opts)
    assert first.age["age_over_percolation"] == 2.0 and young.age is None

    def fail(*a, **k):
        raise AssertionError("percolation_time recomputed")

    monkeypatch.setattr(gelnet.topology, "percolation_time", fail)
    again = gelnet.analyze(path, **opts)
    assert again.age == first.age
    young2 = gelnet.analyze(path, frame=1, **opts)
    assert young2.age is None and any("does not percolate" in n for n in young2.notes)
    # a changed trajectory file is a new key: computed again (and fails here)
    gelnet.io.write_gsd(path, frames[:4])
    with pytest.raises(AssertionError, match="recomputed"):
        gelnet.analyze(path, frame=3, **opts)


def test_age_of_a_run_continued_from_another(tmp_path):
    """A run started from another trajectory (protocol.start) continues that gel: its percolation time is the
    source's and its age the source's at the start frame plus its own time. A trajectory that percolates from its
    first frame on has no percolation time of its own: the age is unknown (None and a note), not infinite."""
    import gelnet.sim as gs
    from helpers import lattice

    sc = lattice(3)
    scattered = sc.replace(positions=sc.positions * 1.5 % 10 - 5)
    src = tmp_path / "src"
    src.mkdir()
    frames = [f.replace(time=10.0 * k + 5.0) for k, f in enumerate([scattered, scattered, sc, sc, sc])]
    gelnet.io.write_gsd(src / "trajectory.gsd", frames)
    gs.load_scene("demo").replace(**{"protocol.equilibrate": 5.0}).write(src / "scene.toml")
    opts = dict(classes=("tetrahedra",), mechanics=False, cache=False, delta=0.01)
    a = gelnet.analyze(src / "trajectory.gsd", **opts)
    assert a.age["percolation_time"] == 20.0 and a.age["age"] == 40.0  # percolates at t = 25, 20 after 5

    cont = tmp_path / "cont"
    cont.mkdir()
    gelnet.io.write_gsd(cont / "trajectory.gsd", [sc.replace(time=10.0 * k) for k in range(3)])
    # no scene beside it: it percolates from its first frame, so its own percolation time is unknown
    b = gelnet.analyze(cont / "trajectory.gsd", **opts)
    assert b.age is None and any("percolates from the trajectory's first frame" in n for n in b.notes)
    gs.load_scene("demo").replace(**{"protocol.start": str(src / "trajectory.gsd"), "protocol.start_frame": 3,
                                     "protocol.equilibrate": 0.0, "protocol.gelate": 30.0}).write(cont / "scene.toml")
    c = gelnet.analyze(cont / "trajectory.gsd", **opts)
    # the source's age at its frame 3 (t = 35: 30 after 5) plus this run's 20
    assert c.age["percolation_time"] == 20.0 and c.age["age"] == 50.0 and c.age["age_over_percolation"] == 2.5
    assert "protocol.start" in c.age["origin_from"]
    (src / "trajectory.gsd").unlink()
    d = gelnet.analyze(cont / "trajectory.gsd", **opts)
    assert d.age is None and any("is not there" in n for n in d.notes)


def test_age_of_a_continued_run_follows_its_source_in_the_cache(tmp_path):
    """The cached age of a continued run is keyed by its source's content too: a rewritten source is seen."""
    import gelnet.sim as gs
    from helpers import lattice

    sc = lattice(3)
    scattered = sc.replace(positions=sc.positions * 1.5 % 10 - 5)
    src, cont = tmp_path / "src", tmp_path / "cont"
    src.mkdir()
    cont.mkdir()
    gelnet.io.write_gsd(src / "trajectory.gsd", [f.replace(time=10.0 * k + 5.0) for k, f in
                                                 enumerate([scattered, scattered, sc, sc, sc])])
    gs.load_scene("demo").replace(**{"protocol.equilibrate": 5.0}).write(src / "scene.toml")
    gelnet.io.write_gsd(cont / "trajectory.gsd", [sc.replace(time=10.0 * k) for k in range(3)])
    gs.load_scene("demo").replace(**{"protocol.start": str(src / "trajectory.gsd"), "protocol.equilibrate": 0.0,
                                     "protocol.gelate": 30.0}).write(cont / "scene.toml")
    opts = dict(classes=("tetrahedra",), mechanics=False, cache=tmp_path / "cache", delta=0.01)
    assert gelnet.analyze(cont / "trajectory.gsd", **opts).age["age"] == 60.0  # 40 at the source's end + 20
    # the source rewritten: it now percolates one frame later (t = 35), so the continued gel is younger
    gelnet.io.write_gsd(src / "trajectory.gsd", [f.replace(time=10.0 * k + 5.0) for k, f in
                                                 enumerate([scattered, scattered, scattered, sc, sc])])
    again = gelnet.analyze(cont / "trajectory.gsd", **opts)
    assert again.age["percolation_time"] == 30.0 and again.age["age"] == 60.0
    assert again.age["age_over_percolation"] == 2.0
