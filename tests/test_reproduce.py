"""gelnet reproduce: the cost estimate, argument errors, and (slow) a tiny end-to-end reproduction."""

import json
from pathlib import Path

import pandas as pd
import pytest

import gelnet.sim as gs
from gelnet.cli import main
from gelnet.reproduce import SYSTEMS, _scene, estimate_cost, reproduce

TINY = {"system.L": 16.0, "protocol.equilibrate": 1.0, "protocol.gelate": 20.0, "protocol.shear.strain": 0.5,
        "output.frame_period": 5000, "output.checkpoint_period": 10000}
FAST = {"preset": "fast", "k_max": 6, "umap_epochs": 50}


def test_cost_estimate_counts_particles_and_steps():
    for system in SYSTEMS:
        for scale in ("reduced", "full"):
            sc = _scene(system, scale, 3, None)
            assert sc.protocol.seed == 3
            c = estimate_cost({"x": sc})["x"]
            sy = sc.system
            beads = round(sy.rho * sy.volume * (1 - sy.phi)) if sy.solvent else 0
            assert c["particles"] == sy.n_colloids + beads
            assert c["steps"] == sum(s.n_steps for s in gs.stages(sc))


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--systems", "medium"]) != 0
    assert "Unknown system 'medium'" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--sim-seeds", "a,b"]) != 0
    assert "--sim-seeds takes comma-separated integers" in capsys.readouterr().err


@pytest.mark.slow
def test_tiny_reproduction_end_to_end(tmp_path):
    out = tmp_path / "repro"
    r = reproduce(out, systems=("bimodal", "small"), sim_seeds=(1, 2), cluster_seeds=(0, 1), cluster_options=FAST,
                  scene_overrides=TINY, say=lambda m: None)
    rec = json.loads((out / "reproduction.json").read_text())
    assert set(rec["systems"]) == {"bimodal", "small"} and all(len(v) == 2 for v in rec["systems"].values())
    assert all(len(v) == 4 for v in r.analyses.values())
    table = pd.read_csv(out / "findings.csv")
    row = table[(table["system"] == "bimodal") & (table["key"] == "broken_other")].iloc[0]
    assert row["n"] == 4  # 2 simulation x 2 clustering seeds, each with yielding tables
    # the quiescent frame is the last one before the shear: the yielding reference of every analysis
    for runs in rec["systems"].values():
        for run in runs:
            summary = json.loads((Path(run["analyses"][0]) / "summary.json").read_text())
            assert summary["params"]["reference"] == run["quiescent_frame"]
            assert summary["yielding"]["frames"] >= 2
    # gelnet report on the reproduction: both systems side by side, the findings over all seeds
    assert main(["report", str(out), "--out", str(out / "report"), "--quiet"]) == 0
    page = (out / "report" / "index.html").read_text()
    assert "Findings: the paper beside gelnet" in page and "bimodal" in page and "small" in page
    # a rerun resumes the finished runs and reuses the cached analyses: the same table
    again = reproduce(out, systems=("bimodal", "small"), sim_seeds=(1, 2), cluster_seeds=(0, 1),
                      cluster_options=FAST, scene_overrides=TINY, say=lambda m: None)
    pd.testing.assert_frame_equal(again.findings, r.findings)


def _simulate_all(runs, engine, progress, jobs, say):
    """The simulations of ``runs`` = [(label, scene, run_dir)] alone, through reproduce's pool: {label: trajectory}."""
    from gelnet.reproduce import _in_pool, _simulate, _threads

    return _in_pool([(label, _simulate, (scene.to_dict(), engine, str(run_dir), progress, _threads(jobs)))
                     for label, scene, run_dir in runs], jobs, say)


def test_parallel_simulations_equal_serial_ones(tmp_path):
    """jobs=2 runs the simulations in two spawned processes: the same trajectories bit for bit as jobs=1."""
    import gsd.hoomd
    import numpy as np

    tiny = {"system.L": 16.0, "protocol.equilibrate": 0.1, "protocol.gelate": 0.5, "protocol.shear.strain": 0.05,
            "output.frame_period": 200}
    runs = [(f"bimodal {s}", _scene("bimodal", "reduced", s, tiny), tmp_path / f"{k}-{s}")
            for k in ("a",) for s in (1, 2)]
    serial = _simulate_all(runs, "embedded", False, 1, lambda m: None)
    runs2 = [(lab, sc, tmp_path / f"b-{lab[-1]}") for lab, sc, _ in runs]
    msgs = []
    parallel = _simulate_all(runs2, "embedded", False, 2, msgs.append)
    assert sorted(m.split(" done")[0] for m in msgs) == ["reproduce: bimodal 1", "reproduce: bimodal 2"]
    for lab in serial:
        with gsd.hoomd.open(serial[lab]) as a, gsd.hoomd.open(parallel[lab]) as b:
            assert len(a) == len(b) > 1
            for fa, fb in zip(a, b):
                np.testing.assert_array_equal(fa.particles.position, fb.particles.position)
                np.testing.assert_array_equal(fa.particles.velocity, fb.particles.velocity)


def test_a_dead_worker_says_what_to_do(tmp_path, monkeypatch):
    """A worker that dies (the classic cause: a script without a __main__ guard under spawn) is one clear error."""
    import concurrent.futures as cf

    from gelnet.sim.rundir import SimulationError

    class DeadPool:
        def __init__(self, *a, **k):
            pass

        def submit(self, *a, **k):
            f = cf.Future()
            f.set_exception(cf.process.BrokenProcessPool("A process in the process pool was terminated abruptly"))
            return f

        def shutdown(self, *a, **k):
            pass

    monkeypatch.setattr(cf, "ProcessPoolExecutor", DeadPool)
    runs = [(f"bimodal {s}", _scene("bimodal", "reduced", s, None), tmp_path / f"r-{s}") for s in (1, 2)]
    with pytest.raises(SimulationError, match=r'if __name__ == "__main__":.*--jobs 1'):
        _simulate_all(runs, "embedded", False, 2, lambda m: None)


def test_wall_estimate_is_the_pools_schedule():
    """The printed wall time: tasks in order, each to the first free worker (a direct simulation of the pool)."""
    import numpy as np

    from gelnet.reproduce import _makespan

    rng = np.random.default_rng(3)
    for _ in range(20):
        t = rng.random(int(rng.integers(1, 7))) * 100
        jobs = int(rng.integers(1, 4))
        events = [0.0] * jobs  # event-driven: the worker that frees first takes the next task
        for x in t:
            events.sort()
            events[0] += x
        assert _makespan(t, jobs) == pytest.approx(max(events))
        # never better than a perfect split, never worse than one at a time
        assert max(t.sum() / jobs, t.max()) - 1e-9 <= _makespan(t, jobs) <= t.sum() + 1e-9
    assert _makespan([10, 10, 5, 5, 1, 1], 2) == 16


def test_quiescent_frame_is_the_last_before_the_shear(tmp_path):
    import numpy as np

    import gelnet
    from gelnet.errors import InvalidInputError
    from gelnet.reproduce import _quiescent_frame

    sc = _scene("bimodal", "reduced", 1, None)
    shear_start = sum(s.n_steps for s in gs.stages(sc) if s.name != "shear")
    frame = gelnet.Frame(positions=np.zeros((2, 3)) + [[0, 0, 0], [3, 0, 0]], radii=np.ones(2),
                         box=gelnet.Box.cube(10.0))
    steps = [0, shear_start - 1000, shear_start, shear_start + 400, shear_start + 800]
    path = tmp_path / "t.gsd"
    gelnet.io.write_gsd(path, [frame.replace(step=s) for s in steps])
    assert _quiescent_frame(path, sc) == 2
    gelnet.io.write_gsd(path, [frame.replace(step=s) for s in steps[:3]])
    with pytest.raises(InvalidInputError, match="not sheared"):
        _quiescent_frame(path, sc)


@pytest.mark.parametrize("kw, match", [
    (dict(cluster_options={"bogus": 1}), "unknown keys"),
    (dict(cluster_seeds=(-3,)), "ints >= 0"),
    (dict(cluster_seeds=()), "is empty"),
    (dict(sim_seeds=(1.5,)), "ints >= 0"),
    (dict(sim_seeds=(True,)), "ints >= 0"),
    (dict(sim_seeds=3), "sequence of ints"),
    (dict(systems=()), "is empty"),
    (dict(engine="bogus"), "'engine' parameter"),
    (dict(scene_overrides="x"), "must be a dict"),
])
def test_arguments_are_checked_before_any_work(tmp_path, kw, match):
    """Every argument is checked before the output directory is made and before the simulations start."""
    from gelnet.errors import InvalidInputError
    from gelnet.reproduce import reproduce

    with pytest.raises(InvalidInputError, match=match):
        reproduce(tmp_path / "out", **kw)
    assert not (tmp_path / "out").exists()


def test_one_system_named_by_a_string_is_one_system(tmp_path):
    from gelnet.errors import InvalidInputError
    from gelnet.reproduce import reproduce

    with pytest.raises(InvalidInputError, match="sim_seeds' parameter of reproduce is empty"):
        reproduce(tmp_path / "out", systems="small", sim_seeds=())  # 'small', not 's', 'm', ...
    from gelnet.errors import MissingFileError
    from gelnet.report import findings

    with pytest.raises(MissingFileError, match="nowhere'"):
        findings(str(tmp_path / "nowhere"))
