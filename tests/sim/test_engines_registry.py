"""The one engine registry (gelnet.sim.engines.ENGINES) and the Engine protocol every engine follows."""

from pathlib import Path

import pytest

import gelnet.sim as gs
from gelnet.cli import _parser
from gelnet.errors import InvalidInputError
from gelnet.sim._cli import _parser as simulate_parser
from gelnet.sim.engines import ENGINES, get_engine
from gelnet.sim.engines.base import Engine

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _choices(parser, dest="engine"):
    return next(a for a in parser._actions if a.dest == dest).choices


def test_registry_names_and_classes():
    assert ENGINES == ("embedded", "lammps", "hoomd")
    for name in ENGINES:
        eng = get_engine(name)
        assert isinstance(eng, Engine) and eng.name == name
        ok, reason = eng.available()
        assert isinstance(ok, bool) and (ok or reason)
    assert get_engine("embedded").available() == (True, "")
    with pytest.raises(InvalidInputError, match="'embedded', 'lammps', 'hoomd'"):
        get_engine("gromacs")


def test_every_reader_of_the_engine_list_uses_the_registry(tmp_path):
    assert tuple(_choices(simulate_parser())) == ENGINES
    sub = next(a for a in _parser()._actions if a.dest == "command").choices
    for command in ("selftest", "reproduce"):
        assert tuple(_choices(sub[command])) == ENGINES
    with pytest.raises(InvalidInputError, match="'embedded', 'lammps', 'hoomd'"):
        gs.run({"name": "x", "system": {"L": 14.0}}, engine="gromacs", out=tmp_path / "x")
    with pytest.raises(InvalidInputError, match="engine"):
        gs.Scene.from_dict({"name": "x", "engine": "gromacs"})
    with pytest.raises(InvalidInputError, match="engine"):
        gs.selftest("gromacs", stream=None)
    # the docs list the registry's engines (CLI table, scene table)
    assert "\\|".join(ENGINES) in (DOCS / "cli.md").read_text()
    assert " \\| ".join(f'"{e}"' for e in ENGINES) in (DOCS / "sim.md").read_text()


def test_cli_engine_flags_are_engine_options():
    """``gelnet simulate``'s engine flags are options of the engines that take them (Engine.options)."""
    assert {"np", "drop_lubrication"} <= set(get_engine("lammps").options)
    assert "device" in get_engine("hoomd").options
    assert get_engine("embedded").options == ()


@pytest.mark.parametrize("engine", ["lammps", "hoomd"])
def test_unknown_engine_option_is_one_clear_error(engine, tmp_path):
    """A misspelt option is named with the ones the engine takes, before anything runs (was a TypeError)."""
    with pytest.raises(InvalidInputError, match=r"Unknown engine_options \['nprocs'\] for the .* engine"):
        gs.run({"name": "x", "system": {"L": 14.0}}, engine=engine, out=tmp_path / "x",
               engine_options={"nprocs": 2})
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("engine", ENGINES)
def test_resume_refuses_another_scenes_run_on_every_engine(engine, tmp_path):
    """Resuming a directory that holds another scene's run is refused before its checkpoint is read (HOOMD did not
    check: it would have continued seed 1's restart.gsd under seed 2's scene)."""
    eng = get_engine(engine)
    if not eng.available()[0]:
        pytest.skip(eng.available()[1])
    a = gs.Scene.from_dict({"name": "x", "system": {"L": 14.0}, "protocol": {"seed": 1}})
    b = a.replace(**{"protocol.seed": 2})
    out = tmp_path / "run"
    out.mkdir()
    a.write(out / "scene.toml")
    (out / eng.checkpoint).write_text("not read")
    with pytest.raises(gs.SimulationError, match=f"holds run {a.run_id}.*this scene is run {b.run_id}"):
        gs.run(b, engine=engine, out=out, resume=True)
