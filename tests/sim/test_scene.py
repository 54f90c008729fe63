import math

import numpy as np
import pytest

import gelnet.sim as gs
from gelnet.errors import InvalidInputError


def test_defaults_follow_the_issue():
    s = gs.Scene()
    ia = s.interactions
    assert (ia.kT, ia.D0_kT, ia.kappa, ia.eta0, ia.dpd_gamma, ia.dpd_A_kT) == (0.1, 12.0, 60.0, 0.3, 4.5, 25.0)
    assert math.isclose(ia.D0, 1.2)
    assert ia.U0(1.0, 2.0) == pytest.approx(1.5 * ia.U0(1.0, 1.0))
    assert ia.U0(2.0, 2.0) == pytest.approx(2.0 * ia.U0(1.0, 1.0))
    assert s.system.colloid_mass(1.0) == pytest.approx(3 * 4 / 3 * math.pi)


def test_counts_give_the_volume_fractions():
    s = gs.Scene.from_dict({"system": {"L": 70.0}})
    sy = s.system
    v = sy.L**3
    assert sy.n_small * 4 / 3 * math.pi / v == pytest.approx(0.1, rel=1e-3)
    assert sy.n_large * 4 / 3 * math.pi * 8 / v == pytest.approx(0.1, rel=1e-3)


def test_toml_round_trip_and_run_id(tmp_path, tiny_scene):
    s = tiny_scene(**{"protocol.shear": {"strain": 0.5, "mason": 5.9, "kappa": 10.0}})
    p = s.write(tmp_path / "scene.toml")
    back = gs.Scene.from_toml(p)
    assert back == s
    assert back.run_id == s.run_id
    assert gs.load_scene(str(p)) == s
    # the name is not part of the id, the physics is
    assert s.replace(name="other").run_id == s.run_id
    assert s.replace(**{"protocol.seed": 4}).run_id != s.run_id
    assert s.replace(**{"interactions.kappa": 59.0}).run_id != s.run_id


def test_run_id_is_stable():
    # the canonical-dict hash must not change between versions/machines for the same scene
    assert gs.Scene().run_id == gs.Scene.from_dict({}).run_id
    assert gs.Scene().run_id == "%s" % gs.Scene().run_id  # noqa: UP031
    assert len(gs.Scene().run_id) == 12 and int(gs.Scene().run_id, 16) >= 0


def test_validation_messages(tiny_scene):
    with pytest.raises(InvalidInputError, match="Unknown key"):
        gs.Scene.from_dict({"system": {"box": 3}})
    with pytest.raises(InvalidInputError, match="'phi' parameter of System"):
        gs.Scene.from_dict({"system": {"phi": -0.1}})
    with pytest.raises(InvalidInputError, match="exactly one of 'mason' and 'rate'"):
        gs.Shear(strain=1.0)
    with pytest.raises(InvalidInputError, match="fidelity 'explicit'"):
        gs.Scene.from_dict({"fidelity": "explicit"})
    with pytest.raises(InvalidInputError, match="'engine' parameter"):
        gs.Scene.from_dict({"engine": "gromacs"})
    with pytest.raises(InvalidInputError, match="pair range"):
        gs.Scene.from_dict({"system": {"L": 8.0}})
    with pytest.raises(InvalidInputError, match="Unknown scene"):
        gs.load_scene("no-such-scene")


def test_mason_mapping():
    # Mn = 6 pi eta rate a^3 / U0_SS with eta = 0.3, U0_SS = D0 a_S = 1.2
    rate = gs.mason_to_shear_rate(5.9)
    assert rate == pytest.approx(5.9 * 1.2 / (6 * math.pi * 0.3))
    assert gs.shear_rate_to_mason(rate) == pytest.approx(5.9)
    s = gs.Scene.from_dict({"protocol": {"shear": {"strain": 1.0, "mason": 5.9}}})
    assert s.shear_rate == pytest.approx(rate)


def test_shipped_scenes_load():
    names = gs.list_scenes()
    for n in ("demo", "paper-bimodal-full", "paper-bimodal-reduced", "paper-small-full", "paper-small-reduced",
              "paper-large-full", "paper-large-reduced"):
        assert n in names
        s = gs.load_scene(n)
        assert s.name == n
    demo = gs.load_scene("demo")
    assert 1900 <= demo.system.n_colloids <= 2100
    assert demo.fidelity == "implicit" and demo.interactions.kappa == 60.0
    full = gs.load_scene("paper-bimodal-full")
    assert full.system.L == 70.0 and full.fidelity == "explicit"
    st = gs.stages(full)
    assert [x.name for x in st] == ["equilibrate", "gelate", "shear"]
    assert st[0].D0 == 0.0 and st[1].D0 == pytest.approx(1.2) and st[2].kappa == 10.0
    assert st[2].rate * st[2].n_steps * full.protocol.dt == pytest.approx(3.0, abs=2e-3)
    assert np.isfinite(full.shear_rate)


def test_shear_relax_is_validated_and_hashed_only_when_set():
    base = gs.Scene.from_dict({"name": "t", "protocol": {"shear": {"strain": 1.0, "rate": 0.1}}})
    same = gs.Scene.from_dict({"name": "t", "protocol": {"shear": {"strain": 1.0, "rate": 0.1, "relax": 0.0}}})
    assert base.run_id == same.run_id  # the fields added later keep earlier run ids at their defaults
    assert gs.Scene.from_dict({"name": "t", "protocol": {"shear": {"strain": 1.0, "rate": 0.1, "relax": 2.0}}}).run_id \
        != base.run_id
    with pytest.raises(InvalidInputError, match="relax"):
        gs.Shear(strain=1.0, rate=0.1, relax=-1.0)


@pytest.mark.parametrize("changes, match", [
    ({"protocol.seed": 2**70}, "'seed' parameter of Protocol"),
    ({"system.L": 1e300}, "beyond any simulation box"),
    ({"system.a_small": 1e-6, "system.a_large": 1e-6}, "would hold about"),
    ({"protocol.dt": 1e-300}, "steps, more than"),
    ({"protocol.shear": {"strain": 1.0, "rate": 1e300}}, "reaches the strain within one step"),
    ({"system.L.x": 1}, "which is a value, not a section"),
])
def test_extreme_scene_values_are_refused_up_front(changes, match):
    """Each was accepted and then failed deep inside an engine (numba typing, overflow, a run that never ends, a
    zero-step shear that never applied its strain)."""
    from gelnet.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=match):
        gs.load_scene("demo").replace(**changes)


def test_a_directory_is_no_scene_file(tmp_path):
    from gelnet.errors import NotAFileError

    (tmp_path / "s.toml").mkdir()
    with pytest.raises(NotAFileError, match="is a directory"):
        gs.Scene.from_toml(tmp_path / "s.toml")


def test_a_shipped_name_is_not_shadowed_by_a_local_file(tmp_path, monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "demo").write_text('name = "mine"\n[system]\nL = 20.0\n')
    assert gs.load_scene("demo").name == "demo"  # the shipped scene
    assert gs.load_scene(Path("demo")).name == "mine"
    assert gs.load_scene("./demo").name == "mine"


def test_reserved_run_files_are_the_engines_own_names():
    """Output names may not take the run directory's own files: the list must follow the modules that name them."""
    from gelnet.sim import rundir
    from gelnet.sim.engines import embedded, hoomd_plan
    from gelnet.sim.scene import _RESERVED_RUN_FILES

    assert {rundir.SCENE_FILE, rundir.STATUS_FILE, embedded.CHECKPOINT, hoomd_plan.RESTART} == set(_RESERVED_RUN_FILES)
