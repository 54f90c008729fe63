"""Runs that start from a trajectory (``protocol.start``): continue a gel, or solvate it for an explicit stage."""

import gsd.hoomd
import numpy as np
import pytest

import gelnet
import gelnet.sim as gs
from gelnet.errors import InvalidInputError
from gelnet.sim.protocol import build_system, initial_state, start_frame


def _gel(tmp_path, L=16.0, seed=3):
    sc = gs.Scene.from_dict({"name": "start-src", "system": {"L": L},
                             "protocol": {"seed": seed, "equilibrate": 0.1, "gelate": 0.4},
                             "output": {"frame_period": 200, "log_period": 100}})
    return sc, gs.run(sc, out=tmp_path / "src")


def test_continue_from_the_last_frame(tmp_path):
    sc, src = _gel(tmp_path)
    cont = sc.replace(**{"protocol.start": str(src.trajectory), "protocol.equilibrate": 0.0,
                         "protocol.gelate": 0.2})
    assert cont.run_id != sc.run_id
    res = gs.run(cont, out=tmp_path / "cont")
    with gsd.hoomd.open(str(src.trajectory)) as a, gsd.hoomd.open(str(res.trajectory)) as b:
        assert [int(f.configuration.step) for f in b] == [0, 200]
        np.testing.assert_array_equal(b[0].particles.position, a[-1].particles.position)
        np.testing.assert_array_equal(b[0].particles.velocity, a[-1].particles.velocity)
    # an earlier frame by index
    x = start_frame(sc.replace(**{"protocol.start": str(src.trajectory), "protocol.start_frame": 1}))
    with gsd.hoomd.open(str(src.trajectory)) as a:
        np.testing.assert_allclose(x.positions, a[1].particles.position, atol=1e-6)


def test_explicit_scene_solvates_the_start(tmp_path):
    sc, src = _gel(tmp_path)
    ex = sc.replace(**{"fidelity": "explicit", "system.solvent": True, "interactions.dpd": True,
                       "protocol.start": str(src.trajectory), "protocol.equilibrate": 0.0, "protocol.gelate": 0.0,
                       "protocol.shear": {"strain": 0.02, "mason": 5.9, "kappa": 10.0, "relax": 0.05}})
    sysd = build_system(ex)
    nc = sysd["n_colloids"]
    pos, vel = initial_state(ex, sysd)
    last = gelnet.io.read_frame(src.trajectory, -1)
    np.testing.assert_allclose(vel[:nc], last.velocities, atol=1e-7)
    np.testing.assert_allclose((sysd["mass"][:, None] * vel).sum(axis=0), 0.0, atol=1e-9)  # no net momentum
    np.testing.assert_allclose(pos[:nc], last.positions, atol=1e-6)
    assert len(pos) > nc and np.all(np.abs(pos) <= ex.system.L / 2)
    # no bead inside a colloid deeper than place_solvent's lattice jitter (0.15 of a ~0.75 spacing)
    box = gelnet.Box.cube(ex.system.L)
    for c, a in zip(pos[:nc], sysd["radii"][:nc]):
        d = np.linalg.norm(box.minimum_image(pos[nc:] - c), axis=1)
        assert d.min() > a - 0.12
    res = gs.run(ex, out=tmp_path / "ex")
    fr = gelnet.io.read_frame(res.trajectory, 0)  # the beads are not colloids
    np.testing.assert_allclose(fr.positions, last.positions, atol=1e-6)
    assert gelnet.io.read_frame(res.trajectory, -1).strain == pytest.approx(0.02, abs=1e-3)


def test_scenes_without_start_keep_their_run_ids():
    # the shipped demo gel was made by run 552ced5f4564 (gelnet/data/demo_gel.json) before the field existed
    assert gs.load_scene("demo").run_id == "552ced5f4564"
    assert gs.load_scene("demo").replace(**{"protocol.start_frame": -1}).run_id == "552ced5f4564"


def test_start_errors_say_what_does_not_match(tmp_path):
    sc, src = _gel(tmp_path)
    with pytest.raises(InvalidInputError, match="not a file"):
        initial_state(sc.replace(**{"protocol.start": str(tmp_path / "missing.gsd")}))
    with pytest.raises(InvalidInputError, match="has 5 frames"):
        initial_state(sc.replace(**{"protocol.start": str(src.trajectory), "protocol.start_frame": 7}))
    with pytest.raises(InvalidInputError, match="colloids, the scene"):
        initial_state(sc.replace(**{"protocol.start": str(src.trajectory), "system.L": 18.0}))
    with pytest.raises(InvalidInputError, match="radii"):
        initial_state(sc.replace(**{"protocol.start": str(src.trajectory), "system.a_large": 2.5,
                                    "system.large_fraction": 0.0}))
    with pytest.raises(InvalidInputError, match="must be a file path"):
        sc.replace(**{"protocol.start": 3})


def test_a_sheared_frame_is_not_a_start():
    from pathlib import Path

    sheared = Path(__file__).resolve().parents[1] / "data" / "demo_sheared.gsd"
    sc = gs.load_scene("demo").replace(**{"protocol.start": str(sheared), "protocol.start_frame": 4})
    with pytest.raises(InvalidInputError, match="tilt is not zero"):
        initial_state(sc)


def test_hoomd_starts_from_the_same_frame(tmp_path):
    """The authors' HOOMD build starts from the same colloids (and solvates them the same way: one initial_state)."""
    pytest.importorskip("hoomd")
    sc, src = _gel(tmp_path)
    ex = sc.replace(**{"fidelity": "explicit", "system.solvent": True, "interactions.dpd": True,
                       "protocol.start": str(src.trajectory), "protocol.equilibrate": 0.0, "protocol.gelate": 0.02})
    runs = {e: gs.run(ex, engine=e, out=tmp_path / e) for e in ("embedded", "hoomd")}
    with gsd.hoomd.open(str(runs["embedded"].trajectory)) as a, gsd.hoomd.open(str(runs["hoomd"].trajectory)) as b:
        assert a[0].particles.N == b[0].particles.N > sc.system.n_colloids
        np.testing.assert_allclose(a[0].particles.position, b[0].particles.position, atol=1e-5)
        np.testing.assert_allclose(a[0].particles.velocity, b[0].particles.velocity, atol=1e-5)
