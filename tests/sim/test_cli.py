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
    # the hoomd engine: runs where HOOMD-blue is installed (the vendored build in CI), else exit 1 with the hint
    try:
        import hoomd  # noqa: F401

        want = 0
    except ImportError:
        want = 1
    args = ["--scene", str(path), "--out", str(tmp_path / "y"), "--engine", "hoomd", "--quiet"]
    assert gs.main_simulate(args) == want


def test_main_simulate_engine_options_checked(tmp_path, capsys):
    path = tiny().write(tmp_path / "tiny.toml")
    # --np belongs to the lammps engine: refused for the embedded engine before anything runs
    assert gs.main_simulate(["--scene", str(path), "--out", str(tmp_path / "z"), "--np", "2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--np" in err and "lammps" in err and "'embedded'" in err
    assert not (tmp_path / "z").exists()
    assert gs.main_simulate(["--scene", str(path), "--out", str(tmp_path / "w"), "--device", "gpu", "--engine",
                             "lammps", "--quiet"]) == 2
    assert "hoomd" in capsys.readouterr().err
    # the Python API refuses options the embedded engine does not take
    import pytest

    from gelnet.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="engine_options"):
        gs.run(tiny(), out=tmp_path / "v", engine_options={"np": 2})


def test_main_simulate_forwards_lammps_options(tmp_path, monkeypatch):
    from gelnet.sim.engines.lammps import LammpsEngine

    seen = {}

    class Stop(Exception):
        pass

    def fake_run(self, scene, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(LammpsEngine, "run", fake_run)
    path = tiny().write(tmp_path / "tiny.toml")
    import pytest

    with pytest.raises(Stop):
        gs.main_simulate(["--scene", str(path), "--out", str(tmp_path / "u"), "--engine", "lammps", "--np", "2",
                          "--drop-lubrication", "--quiet"])
    assert seen["np"] == 2 and seen["drop_lubrication"] is True and seen["resume"] is False
