"""The README's first command, end to end: simulate the demo gel, quench it, analyse it, draw the report."""

import json

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.cli import main


@pytest.mark.slow
def test_demo_end_to_end(tmp_path, monkeypatch):
    monkeypatch.setenv("GELNET_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "analysis" / "summary.json").read_text())
    # the paper's kind of gel: bimodal, percolating, mean coordination 4-8 (issue 7's demo contract)
    assert 4 <= summary["mean_coordination"] <= 8
    assert summary["largest_component_fraction"] > 0.9
    assert summary["classes"] == ["tetrahedra", "bipyramids", "ebc", "bridges"]
    assert summary["params"]["quench"] is True
    # the gel's age in units of its percolation time, measured on the demo trajectory
    assert summary["age"]["percolation_time"] > 0 and summary["age"]["age_over_percolation"] > 1
    # the demo simulates the demo scene itself (its own seed), i.e. the gel shipped as gelnet.datasets.demo_gel()
    import gelnet.sim as gs

    ran = gs.Scene.from_toml(out / "sim" / "scene.toml")
    assert ran.run_id == gs.load_scene("demo").run_id == gelnet.datasets.demo_gel_info()["run_id"]
    table = pd.read_csv(out / "analysis" / "bonds.csv")
    frame = gelnet.io.read_frame(out / "sim" / "trajectory.gsd")
    assert set(table["kind"]) <= {"SS", "SL", "LL"} and frame.n_particles == summary["particles"]
    assert table["high_ebc"].sum() == int(np.ceil(0.1 * len(table) - 1e-9))
    assert set(table["bridge"]) <= {"none", "SB", "MB"} and (table["bridge"] == "SB").any()
    # the report draws every quiescent figure from this run
    assert main(["report", str(out / "analysis"), "--out", str(out / "report"), "--quiet"]) == 0
    for name in ("fig1e_overlaps", "fig1f_ebc_ccdf", "fig2_composition", "fig3_moduli"):
        assert (out / "report" / f"{name}.png").stat().st_size > 1000
    # running the demo again reuses the finished simulation (resume) and the analysis cache
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
