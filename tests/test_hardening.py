"""Issue 16: bad inputs give a correct result or a typed error; outputs and caches survive interruption and damage.

The typed errors themselves are the cases of tests/error_cases.py (docs/errors.md). Here: the inputs that must
give a *correct* result, each against an independent reference, and the fault tests, which interrupt every
writer of the command line at random points (the private ``gelnet._atomic._fault_hook``; the simulation's
step loop) and check that the output is all-or-nothing and that a rerun equals a clean run.
"""

from __future__ import annotations

import io
import json
import os
import warnings
from pathlib import Path

import gsd.hoomd
import networkx as nx
import numpy as np
import pandas as pd
import pytest

import gelnet
import gelnet._atomic as atomic
from error_cases import small_frame, table_df, write_plain_gsd
from gelnet import errors as E
from gelnet.cli import main

_SEED = int(os.environ.get("GELNET_TEST_SEED", np.random.SeedSequence().entropy % 2**31))


# ---------------------------------------------------------------------------- tables
def test_comment_lines_before_the_header_are_skipped(tmp_path):
    body = table_df().to_csv(index=False)
    (tmp_path / "c.csv").write_text("# exported by ImageJ\n#  units: um\n" + body)
    ref = pd.read_csv(io.StringIO(body))  # the same table without comments, read by pandas alone
    f = gelnet.io.read_frame(tmp_path / "c.csv", index=0)
    np.testing.assert_array_equal(f.positions, ref[["x", "y", "z"]].to_numpy())
    np.testing.assert_array_equal(f.radii, ref["radius"].to_numpy())


def test_integral_float_frame_column_splits_frames(tmp_path):
    df = table_df(6)
    df["frame"] = [0.0, 0.0, 0.0, 2.0, 2.0, 2.0]  # what a CSV with empty cells elsewhere gives
    with gelnet.io.open(df) as t:
        assert len(t) == 2 and [t[k].step for k in range(2)] == [0, 2]
        np.testing.assert_array_equal(t[1].positions, df[["x", "y", "z"]].to_numpy()[3:])


def test_scale_in_range_is_applied_exactly(tmp_path):
    df = table_df()
    with gelnet.io.open(df, scale=[1e-7, 1e-7, 3e-7], radius_scale=1e-7) as t:
        f = t[0]
    np.testing.assert_array_equal(f.positions, df[["x", "y", "z"]].to_numpy() * [1e-7, 1e-7, 3e-7])
    np.testing.assert_array_equal(f.radii, df["radius"].to_numpy() * 1e-7)


# ---------------------------------------------------------------------------- GSD
def test_gsd_varying_n_reads_each_frames_own_radii(tmp_path):
    f0 = small_frame(3).replace(radii=np.array([1.0, 1.0, 0.9]))
    f1 = small_frame(4).replace(radii=np.array([0.8, 1.0, 1.0, 0.7]))
    p = write_plain_gsd(tmp_path / "grow.gsd", [f0, f1])
    with gsd.hoomd.open(str(p)) as raw, gelnet.io.open(p) as t:  # reference: gsd's own reader
        for k in range(2):
            np.testing.assert_array_equal(t[k].radii, np.asarray(raw[k].particles.diameter, float) / 2)
            np.testing.assert_array_equal(t[k].positions, np.asarray(raw[k].particles.position, float))
    # diameters in frame 0 only: frame 0 is fine, frame 1 needs radius= (covered in error_cases), and with it
    p2 = write_plain_gsd(tmp_path / "grow0.gsd", [f0, f1], diameter_frames={0})
    with gelnet.io.open(p2, radius=0.75) as t:
        np.testing.assert_array_equal(t[1].radii, np.full(4, 0.75))
    with gelnet.io.open(p2) as t:
        np.testing.assert_array_equal(t[0].radii, f0.radii.astype(np.float32).astype(float))


def test_gsd_unwrapped_positions_a_few_boxes_out_are_read(tmp_path):
    f = small_frame(3)
    shifted = f.replace(positions=f.positions + [24.0, -36.0, 0.0])  # 2 and 3 boxes of 12 out
    p = write_plain_gsd(tmp_path / "unwrapped.gsd", [shifted])
    got = gelnet.io.read_frame(p)
    np.testing.assert_array_equal(got.positions, shifted.positions.astype(np.float32).astype(float))
    from gelnet.topology import contact_network

    assert contact_network(got).n_bonds == contact_network(f).n_bonds == 2


def test_large_but_resolvable_coordinates_give_the_same_bonds(rng):
    from gelnet.topology import contact_network

    n = 60
    box = gelnet.Box(8, 8, 8, periodic=(False,) * 3)
    pos = rng.uniform(-4, 4, size=(n, 3))
    f = gelnet.Frame(pos, 0.5, box)
    # O(N^2) reference on the unshifted coordinates, away from the threshold
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) - 1.0
    iu = np.triu_indices(n, 1)
    assert np.all(np.abs(d[iu] - 0.05) > 1e-6)
    want = {(int(a), int(b)) for a, b in zip(*iu) if d[a, b] <= 0.05}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.OverlapWarning)
        for shift in (0.0, 1e5, 1e7):
            g = f.replace(positions=pos + shift, box=gelnet.Box(8, 8, 8, periodic=(False,) * 3))
            net = contact_network(g)
            assert set(zip(net.i.tolist(), net.j.tolist())) == want


# ---------------------------------------------------------------------------- mechanics
@pytest.mark.parametrize("d", [1.9, 1.7, 1.66])
def test_minimize_separates_a_deep_overlap_at_kappa_1000(d):
    from gelnet.mechanics import Morse, minimize

    f = gelnet.Frame([[0.0, 0, 0], [d, 0, 0]], 1.0, gelnet.Box.cube(12))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.OverlapWarning)
        res = minimize(f, potential=Morse(kappa=1000.0))
    # Morse's minimum is at contact (h = 0): centre distance a_i + a_j = 2
    r = np.linalg.norm(f.box.minimum_image(res.frame.positions[1] - res.frame.positions[0]))
    assert abs(r - 2.0) < 1e-9 and res.converged and np.all(np.isfinite(res.eigenvalues))


def test_overflowing_overlap_is_fixed_by_the_advice_in_its_message():
    from gelnet.mechanics import Morse, minimize

    f = gelnet.Frame([[0.0, 0, 0], [1.0, 0, 0]], 1.0, gelnet.Box.cube(12))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.OverlapWarning)
        with pytest.raises(E.InvalidInputError, match="softer potential"):
            minimize(f, potential=Morse(kappa=1000.0))
        soft = minimize(f, potential=Morse(kappa=10.0)).frame
        res = minimize(soft, potential=Morse(kappa=1000.0))
    r = np.linalg.norm(res.frame.positions[1] - res.frame.positions[0])
    assert abs(r - 2.0) < 1e-9


@pytest.fixture(scope="module")
def demo_frames():
    from gelnet.datasets import demo_gel
    from gelnet.mechanics import Morse, minimize

    f = demo_gel()
    noisy = f.replace(positions=f.positions + 0.02 * np.random.default_rng(1).standard_normal(f.positions.shape))
    return f, noisy, minimize(f, potential=Morse()).frame


def test_force_balance_warning_and_analyze_note(demo_frames):
    from gelnet.mechanics import Morse, shear_modulus

    raw, noisy, quenched = demo_frames
    with pytest.warns(E.ForceBalanceWarning, match="force balance"):
        shear_modulus(noisy, potential=Morse())
    # at a minimum: no warning, and G >= 0 (the minimised energy's curvature; independent of the warning logic)
    with warnings.catch_warnings():
        warnings.simplefilter("error", E.ForceBalanceWarning)
        res = shear_modulus(quenched, potential=Morse())
    assert res.G > -1e-9 * res.G_A
    a = gelnet.analyze(noisy, classes=(), cache=False)
    assert any("force balance" in n for n in a.notes)
    assert any("force balance" in n for n in a.to_dict()["notes"])


# ---------------------------------------------------------------------------- outputs
def test_write_gsd_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        gelnet.io.write_gsd(tmp_path / "a.gsd", small_frame(3))
    finally:
        os.umask(old)
    assert (tmp_path / "a.gsd").stat().st_mode & 0o777 == 0o640
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_destination_is_checked_before_any_work(tmp_path, monkeypatch):
    import gelnet.analysis
    import gelnet.io

    def boom(*a, **k):
        raise AssertionError("work started before the destination was checked")

    monkeypatch.setattr(gelnet.analysis, "analyze", boom)
    monkeypatch.setattr(gelnet.io, "read_frame", boom)
    p = write_plain_gsd(tmp_path / "gel.gsd", [small_frame(3)])
    (tmp_path / "file").write_text("x")
    assert main(["analyze", str(p), "--out", str(tmp_path / "file"), "--no-cache"]) == 1
    assert main(["contacts", str(p), "--out", str(tmp_path / "b.xlsx")]) == 1
    assert not (tmp_path / "b.xlsx").exists()


def test_contacts_writes_the_suffixes_it_accepts(tmp_path):
    p = write_plain_gsd(tmp_path / "gel.gsd", [small_frame(3)])
    for name, read in (("b.csv", pd.read_csv), ("b.tsv", lambda f: pd.read_csv(f, sep="\t")),
                       ("b.parquet", pd.read_parquet)):
        assert main(["contacts", str(p), "--out", str(tmp_path / name), "--quiet"]) == 0
        assert read(tmp_path / name)[["i", "j"]].values.tolist() == [[0, 1], [1, 2]]


# ---------------------------------------------------------------------------- cache
@pytest.fixture
def chain_frame():
    # a chain with a branch: EBC differs between bonds
    pos = [[2.02 * k, 0.0, 0.0] for k in range(6)] + [[4.04, 2.02, 0.0], [4.04, 4.04, 0.0]]
    return gelnet.Frame(np.array(pos) + 1.0, 1.0, gelnet.Box.cube(30))


def _ebc_reference(frame):
    """networkx EBC / n_bonds on the contact graph (independent of gelnet's EBC and cache)."""
    from gelnet.topology import contact_network

    net = contact_network(frame)
    g = nx.Graph(list(zip(net.i.tolist(), net.j.tolist())))
    eb = nx.edge_betweenness_centrality(g, normalized=False)
    return np.array([eb[(a, b)] if (a, b) in eb else eb[(b, a)] for a, b in zip(net.i, net.j)]) / net.n_bonds


def _damage(kind, f: Path):
    from gelnet._cache import content_digest

    data = f.read_bytes()
    if kind == "truncated":
        f.write_bytes(data[: len(data) // 2])
    elif kind == "garbled":
        b = bytearray(data)
        for k in range(40, len(b) - 40, 7):
            b[k] ^= 0xFF
        f.write_bytes(bytes(b))
    else:
        with np.load(f) as z:
            arrays = {k: z[k] for k in z.files}
        digest = arrays.pop("__sha256__")
        if kind == "wrong values":  # valid structure, values changed: the stored digest no longer matches
            arrays["raw"] = arrays["raw"] * 2
        elif kind == "wrong length":  # a self-consistent entry that does not fit the network
            arrays["raw"] = arrays["raw"][:-1]
            digest = np.array(content_digest(arrays))
        elif kind == "missing key":
            del arrays["raw"]
            digest = np.array(content_digest(arrays))
        with open(f, "wb") as fh:
            np.savez(fh, **arrays, __sha256__=digest)


@pytest.mark.parametrize("kind", ["truncated", "garbled", "wrong values", "wrong length", "missing key"])
def test_damaged_cache_entry_is_recomputed_and_overwritten(tmp_path, chain_frame, kind):
    cache = tmp_path / "cache"
    want = _ebc_reference(chain_frame)
    first = gelnet.analyze(chain_frame, classes=("ebc",), mechanics=False, cache=cache)
    np.testing.assert_allclose(first.bond_table["ebc"], want, rtol=1e-12)
    (entry,) = cache.glob("ebc-*.npz")
    _damage(kind, entry)
    with pytest.warns(E.CacheWarning, match=entry.name) as rec:
        again = gelnet.analyze(chain_frame, classes=("ebc",), mechanics=False, cache=cache)
    assert len([w for w in rec if issubclass(w.category, E.CacheWarning)]) == 1
    assert again.cached["ebc"] is False
    np.testing.assert_allclose(again.bond_table["ebc"], want, rtol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", E.CacheWarning)
        third = gelnet.analyze(chain_frame, classes=("ebc",), mechanics=False, cache=cache)
    assert third.cached["ebc"] is True
    np.testing.assert_allclose(third.bond_table["ebc"], want, rtol=1e-12)


def test_damaged_entry_warns_once_per_file(tmp_path):
    from gelnet._cache import Cache

    c = Cache(tmp_path)
    key = c.key("x", input="once")
    c.put(key, {"a": np.arange(3)})
    c._file(key).write_bytes(b"garbage")
    with pytest.warns(E.CacheWarning) as rec:
        assert c.get(key) is None and c.get(key) is None
    assert len(rec) == 1


def test_unwritable_cache_directory_runs_uncached(tmp_path, chain_frame):
    (tmp_path / "file").write_text("not a directory")
    with pytest.warns(E.CacheWarning, match="running uncached"):
        a = gelnet.analyze(chain_frame, classes=("ebc",), mechanics=False, cache=tmp_path / "file" / "sub")
    np.testing.assert_allclose(a.bond_table["ebc"], _ebc_reference(chain_frame), rtol=1e-12)


# ---------------------------------------------------------------------------- interruption
class _Interrupt:
    """A fault hook raising KeyboardInterrupt at the ``at``-th write point (None: count the points)."""

    def __init__(self, at=None):
        self.at, self.points = at, []

    def __call__(self, point):
        self.points.append(point)
        if self.at is not None and len(self.points) == self.at + 1:
            raise KeyboardInterrupt


def _snapshot(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())} if d.exists() else {}


def _comparable(files: dict) -> dict:
    """Files of an output directory with the run-dependent parts dropped (timings in summary.json, the manifest
    that holds its digest)."""
    out = {k: v for k, v in files.items() if k not in ("summary.json", "manifest.json") and not k.endswith(".png")}
    if "summary.json" in files:
        s = json.loads(files["summary.json"])
        for k in ("timings", "seconds", "cached"):
            s.pop(k, None)
        out["summary.json"] = s
    out["names"] = sorted(files)
    return out


def _interrupt_points(n_points, slow):
    rng = np.random.default_rng(_SEED)
    return list(range(n_points)) if slow else sorted(rng.choice(n_points, size=min(3, n_points), replace=False))


def _fault_run(monkeypatch, capsys, argv, at):
    hook = _Interrupt(at)
    monkeypatch.setattr(atomic, "_fault_hook", hook)
    rc = main(argv)
    monkeypatch.setattr(atomic, "_fault_hook", None)
    return rc, capsys.readouterr().err.strip().splitlines(), hook


def _writer_fault_test(tmp_path, monkeypatch, capsys, make_argv, out: Path, slow: bool):
    """Interrupt ``gelnet <argv>`` at write points over an earlier output in ``out``; check all-or-nothing and
    that a rerun equals a clean run."""
    clean = tmp_path / "clean"
    assert main(make_argv(clean)) == 0
    capsys.readouterr()
    rc, _, counter = _fault_run(monkeypatch, capsys, make_argv(tmp_path / "count"), None)
    assert rc == 0 and counter.points
    for at in _interrupt_points(len(counter.points), slow):
        before = _snapshot(out)
        rc, err, _ = _fault_run(monkeypatch, capsys, make_argv(out), at)
        where = f"interrupted at {counter.points[at]!r}"
        assert rc == 130 and len(err) == 1 and "interrupted" in err[0], (where, err)
        assert _snapshot(out) == before, f"{where}: the output changed (not all-or-nothing)"
        leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
        assert not leftovers, (where, leftovers)
    assert main(make_argv(out)) == 0
    capsys.readouterr()
    assert _comparable(_snapshot(out)) == _comparable(_snapshot(clean))
    atomic.check_manifest(out, required=True)


@pytest.fixture
def chain_gsd(tmp_path, chain_frame):
    return write_plain_gsd(tmp_path / "chain.gsd", [chain_frame])


def _analyze_argv(path, delta="0.05"):
    return lambda out: ["analyze", str(path), "--out", str(out), "--classes", "tetrahedra,ebc", "--no-cache",
                        "--quiet", "--delta", delta]


def test_interrupted_analyze_is_all_or_nothing(tmp_path, monkeypatch, capsys, chain_gsd, request):
    out = tmp_path / "runs" / "analysis"
    # an earlier run of other settings in the destination: an interruption must not mix the two
    assert main(_analyze_argv(chain_gsd, "0.1")(out)) == 0
    _writer_fault_test(tmp_path, monkeypatch, capsys, _analyze_argv(chain_gsd), out, slow=False)


@pytest.mark.slow
def test_interrupted_analyze_at_every_point(tmp_path, monkeypatch, capsys, chain_gsd):
    out = tmp_path / "runs" / "analysis"
    assert main(_analyze_argv(chain_gsd, "0.1")(out)) == 0
    _writer_fault_test(tmp_path, monkeypatch, capsys, _analyze_argv(chain_gsd), out, slow=True)


def test_interrupted_contacts_is_all_or_nothing(tmp_path, monkeypatch, capsys, chain_gsd):
    out = tmp_path / "runs" / "bonds.csv"
    out.parent.mkdir()
    argv = lambda o: ["contacts", str(chain_gsd), "--out", str(o), "--quiet"]  # noqa: E731
    rc, err, counter = _fault_run(monkeypatch, capsys, argv(out), 0)
    assert rc == 130 and len(err) == 1 and not out.exists() and not list(out.parent.iterdir())
    assert main(argv(out)) == 0 and main(argv(tmp_path / "clean.csv")) == 0
    assert out.read_bytes() == (tmp_path / "clean.csv").read_bytes()


def test_interrupted_report_is_all_or_nothing(tmp_path, monkeypatch, capsys, chain_gsd):
    pytest.importorskip("matplotlib")
    analysis = tmp_path / "analysis"
    assert main(_analyze_argv(chain_gsd)(analysis)) == 0
    out = tmp_path / "runs" / "report"
    argv = lambda o: ["report", str(analysis), "--out", str(o), "--quiet"]  # noqa: E731
    _writer_fault_test(tmp_path, monkeypatch, capsys, argv, out, slow=False)


def test_report_refuses_a_mixed_analysis_directory(tmp_path, chain_gsd):
    analysis = tmp_path / "analysis"
    assert main(_analyze_argv(chain_gsd)(analysis)) == 0
    from gelnet.report import load_run

    load_run(analysis)  # complete: fine
    (analysis / "overlaps.csv").write_text("class,n\n")  # a file of another run
    with pytest.raises(E.CorruptFileError, match="overlaps.csv"):
        load_run(analysis)


# ---------------------------------------------------------------------------- simulate
@pytest.fixture
def tiny_scene_file(tmp_path):
    import gelnet.sim as gs

    base = {"name": "tiny", "system": {"L": 16.0, "phi": 0.2, "large_fraction": 0.5},
            "protocol": {"seed": 3, "equilibrate": 0.2, "gelate": 0.3},
            "output": {"frame_period": 100, "log_period": 50, "checkpoint_period": 200}}
    return gs.Scene.from_dict(base).write(tmp_path / "tiny.toml")


def _positions(path):
    with gsd.hoomd.open(str(path)) as t:
        return [np.array(f.particles.position) for f in t]


@pytest.mark.parametrize("style", ["KeyboardInterrupt", "numba SystemError"])
def test_interrupted_simulate_exits_130_and_resumes(tmp_path, monkeypatch, capsys, tiny_scene_file, style):
    import gelnet.sim.engines.embedded as eng

    clean = tmp_path / "clean"
    assert main(["simulate", "--scene", str(tiny_scene_file), "--out", str(clean), "--quiet"]) == 0
    n_calls = {"n": 0}
    stop = int(np.random.default_rng(_SEED).integers(2, 6))
    original = eng.EmbeddedRun.advance

    def advance(self, n):
        n_calls["n"] += 1
        if n_calls["n"] == stop:
            if style == "KeyboardInterrupt":
                raise KeyboardInterrupt
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as exc:  # what numba's dispatcher gives for a Ctrl-C inside a kernel
                raise SystemError("<numba.core.dispatcher> returned a result with an exception set") from exc
        return original(self, n)

    monkeypatch.setattr(eng.EmbeddedRun, "advance", advance)
    out = tmp_path / "run"
    capsys.readouterr()
    rc = main(["simulate", "--scene", str(tiny_scene_file), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and len(err) == 1 and "--resume" in err[0], (stop, err)
    with np.load(out / eng.CHECKPOINT) as z:  # a valid checkpoint of this run
        assert str(z["run_id"]) == gelnet.sim.Scene.from_toml(tiny_scene_file).run_id
    monkeypatch.setattr(eng.EmbeddedRun, "advance", original)
    assert main(["simulate", "--scene", str(tiny_scene_file), "--out", str(out), "--quiet", "--resume"]) == 0
    got, want = _positions(out / "trajectory.gsd"), _positions(clean / "trajectory.gsd")
    assert len(got) == len(want) and all(np.array_equal(a, b) for a, b in zip(got, want))


@pytest.mark.parametrize("engine", ["lammps", "hoomd"])
def test_interrupted_simulate_names_each_engines_checkpoint(tmp_path, monkeypatch, capsys, tiny_scene_file, engine):
    """The Ctrl-C line looks for the checkpoint file of the engine that ran (restart.gsd, lammps-checkpoint.json)."""
    from gelnet.sim.engines import get_engine

    cls = type(get_engine(engine))
    out = tmp_path / "run"

    def run(self, scene, *, out=None, **kw):
        Path(out).mkdir(parents=True)
        (Path(out) / self.checkpoint).write_text("x")
        raise KeyboardInterrupt

    monkeypatch.setattr(cls, "run", run)
    capsys.readouterr()
    rc = main(["simulate", "--scene", str(tiny_scene_file), "--engine", engine, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and len(err) == 1 and "checkpoint" in err[0] and "--resume" in err[0], err
