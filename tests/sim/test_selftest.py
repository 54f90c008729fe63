"""``gelnet selftest``: its formulas against finite differences, a broken engine fails, the embedded one passes."""

import io
import math
import sys

import numpy as np
import pytest

import gelnet.sim as gs
from gelnet.cli import main
from gelnet.sim import _selftest as S


def test_formulas_are_minus_energy_derivatives():
    # Morse: U = U0 (e^{-2 k h} - 2 e^{-k h}); contact energies of docs/sim.md
    U0, k, eps = 1.8, 60.0, 1e-7
    for h in (-0.01, 0.003, 0.02, 0.07):
        U = lambda x: U0 * (math.exp(-2 * k * x) - 2 * math.exp(-k * x))  # noqa: E731
        assert S._morse(h, U0, k, 0.1) == pytest.approx(-(U(h + eps) - U(h - eps)) / (2 * eps), rel=1e-6)
    fc, dc = 1000.0, 1e-3
    Uc = lambda h: fc * (dc / 4 - h + h * h / 2) if h <= 0 else fc * dc / 4 * (1 - h / dc) ** 4  # noqa: E731
    for h in (-0.01, -1e-4, 2e-4, 7e-4):
        assert S._contact(h, 1.0, 1.0, fc, dc) == pytest.approx(-(Uc(h + 1e-9) - Uc(h - 1e-9)) / 2e-9, rel=1e-5)
    assert S._contact(2e-3, 1.0, 1.0, fc, dc) == 0.0
    assert S._morse(0.1, U0, k, 0.1) == 0.0
    # DPD: A w, w = 1 - h / h_c, and the colloid-bead cutoffs 0.260 / 0.080 of issue 7
    assert S._dpd(0.5, 2.5, 1.0, 4.5, 0.0) == pytest.approx(1.25)
    assert (1 + 1) ** (1 / 3) - 1 == pytest.approx(0.260, abs=5e-4)
    assert (1 + 8) ** (1 / 3) - 2 == pytest.approx(0.080, abs=5e-4)


def test_force_rows_embedded_pass():
    fn, reason = S._engine_forces("embedded")
    assert reason is None
    rows = S.force_rows("embedded", fn)
    checks = {r.check for r in rows}
    assert {"morse+contact", "three particles", "lubrication", "dpd conservative", "dpd drag",
            "dpd drag (on h)"} <= checks
    assert {r.pair for r in rows} >= {"SS", "SL", "LL", "WW", "SW", "LW"}
    bad = [r for r in rows if not r.passed]
    assert not bad, bad


def test_a_wrong_engine_fails_the_rows():
    fn, _ = S._engine_forces("embedded")

    def off_by_a_bit(scene, stage, pos, typ, box, *, vel=None):
        F, W = fn(scene, stage, pos, typ, box, vel=vel)
        return F * (1 + 1e-6), W

    rows = S.force_rows("embedded", off_by_a_bit)
    assert sum(not r.passed for r in rows) >= len(rows) - 2  # all but rows with (near) zero force


def test_hoomd_missing_exits_2(monkeypatch):
    monkeypatch.setitem(sys.modules, "hoomd", None)
    buf = io.StringIO()
    res = gs.selftest("hoomd", quick=True, stream=buf)
    assert res.exit_code == 2 and not res.passed
    assert "conda install -c conda-forge hoomd" in buf.getvalue() and "not on PyPI" in res.message
    assert main(["selftest", "--engine", "hoomd", "--quick"]) == 2


def test_lammps_reports_or_runs(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)
    res = gs.selftest("lammps", quick=True, stream=None)
    assert res.exit_code == 2 and "lammps" in res.message


def test_selftest_embedded_quick_passes():
    buf = io.StringIO()
    res = gs.selftest("embedded", quick=True, stream=buf)
    out = buf.getvalue()
    assert res.exit_code == 0, out
    assert "PASS" in out and "FAIL" not in out
    assert res.smoke["nan_free"] and res.smoke["reads_back"] and res.smoke["bonds"] >= 1
    assert 0.7 < res.smoke["kT_ratio"] < 1.6
    df = res.to_dataframe()
    assert len(df) == len(res.rows) and df["passed"].all()
    assert np.all(df["error"] <= df["tolerance"])
