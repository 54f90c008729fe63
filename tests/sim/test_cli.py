import gsd.hoomd

import gelnet.sim as gs

from .conftest import tiny


def test_main_simulate_runs_a_scene_file(tmp_path, capsys):
    path = tiny(**{"protocol.gelate": 0.3}).write(tmp_path / "tiny.toml")
    out = tmp_path / "run"
    assert gs.main_simulate(["--scene", str(path), "--out", str(out), "--seed", "11"]) == 0
    text = capsys.readouterr()
    assert "mean coordination" in text.out and "trajectory:" in text.out
    assert "run " in text.err
    scene = gs.Scene.from_toml(out / "scene.toml")
    assert scene.protocol.seed == 11
    with gsd.hoomd.open(str(out / "trajectory.gsd")) as t:
        assert t[-1].configuration.step == 500
    # a second start refuses, --resume finishes (nothing left to do)
    assert gs.main_simulate(["--scene", str(path), "--out", str(out), "--seed", "11", "--quiet"]) == 1
    assert "already holds a run" in capsys.readouterr().err
    assert gs.main_simulate(["--scene", str(path), "--out", str(out), "--seed", "11", "--quiet", "--resume"]) == 0


def test_main_simulate_usage_errors(tmp_path, capsys):
    assert gs.main_simulate(["--scene", "nope", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "Unknown scene" in capsys.readouterr().err
    path = tiny().write(tmp_path / "tiny.toml")
    assert gs.main_simulate(["--scene", str(path), "--out", str(tmp_path / "y"), "--engine", "hoomd", "--quiet"]) == 1
