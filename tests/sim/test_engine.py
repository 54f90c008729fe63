"""Dynamics of the embedded engine: equipartition, Lees-Edwards shear, resume after a kill, gelation."""

import gsd.hoomd
import numpy as np
import pytest

import gelnet
import gelnet.sim as gs
from gelnet.sim.engines import base
from gelnet.sim.engines.base import _Killed

from .conftest import tiny

PT = "md/compute/ThermodynamicQuantities/pressure_tensor"


def _frames(path):
    with gsd.hoomd.open(str(path)) as t:
        return list(t)


def _unwrapped(f):
    Lx, Ly, Lz, xy = f.configuration.box[:4]
    M = np.array([[Lx, xy * Ly, 0], [0, Ly, 0], [0, 0, Lz]])
    return f.particles.position.astype(float) + f.particles.image.astype(float) @ M.T


def test_langevin_equipartition(tmp_path, seed):
    sc = tiny(**{"system.L": 30.0, "system.phi": 0.05, "interactions.morse": False, "protocol.seed": seed % 2**31,
                 "protocol.equilibrate": 0.0, "protocol.gelate": 100.0, "output.frame_period": 250,
                 "output.log_period": 5000, "output.checkpoint_period": 100000})
    res = gs.run(sc, out=tmp_path / "eq")
    frames = _frames(res.trajectory)[1:]
    m = frames[0].particles.mass.astype(float)
    big = frames[0].particles.typeid == 1
    ke = np.array([(m[:, None] * f.particles.velocity.astype(float) ** 2).sum(axis=1) / 3 for f in frames])
    kT = 0.1
    # measured over 16 seeds: all +0.37 % +- 0.81 %, small +0.29 % +- 0.84 %, large +1.0 % +- 3.6 % (20 large
    # colloids with a momentum relaxation time m/zeta = 8.9); the bounds are 5 sigma (seeds change every run)
    assert ke.mean() == pytest.approx(kT, rel=0.045)
    assert ke[:, ~big].mean() == pytest.approx(kT, rel=0.045)
    assert ke[:, big].mean() == pytest.approx(kT, rel=0.18)


def _sheared(tmp_path, seed, **extra):
    changes = {"system.L": 16.0, "protocol.seed": seed % 2**31, "protocol.equilibrate": 0.05, "protocol.gelate": 0.05,
               "protocol.shear": {"strain": 2.6, "rate": 2.0}, "output.shear_frame_period": 10,
               "output.shear_log_period": 10, "output.checkpoint_period": 100000}
    changes.update(extra)
    sc = tiny(**changes)
    return sc, gs.run(sc, out=tmp_path / "shear")


def test_lees_edwards_continuity_across_tilt_flips(tmp_path, seed):
    # a Brownian ideal gas (no pair forces) so that each path is smooth enough for a trapezoid check
    sc, res = _sheared(tmp_path, seed, **{"interactions.morse": False, "interactions.contact": False})
    frames = [f for f in _frames(res.trajectory) if f.log["gelnet/shear_rate"][0] > 0]
    xy = np.array([f.configuration.box[3] for f in frames])
    strain = np.array([f.log["gelnet/strain"][0] for f in frames])
    assert np.all(np.abs(xy) <= 0.5 + 1e-12)
    assert np.sum(np.diff(xy) < -0.5) == 3  # HOOMD flips at strain 0.5, 1.5 and 2.5
    assert strain[-1] == pytest.approx(2.6, abs=3e-3) and np.all(np.diff(strain) > 0)
    d = (xy - strain) % 1.0  # xy = strain modulo 1 (gsd stores the box in float32)
    assert np.all(np.minimum(d, 1 - d) < 1e-6)
    rate = 2.0
    dt = 10 * sc.protocol.dt
    for a, b in zip(frames[:-1], frames[1:]):
        ua, ub = _unwrapped(a), _unwrapped(b)
        # unwrapped lab velocity: the remapped velocity plus the image's streaming velocity rate * Ly * n_y
        va = a.particles.velocity.astype(float)
        vb = b.particles.velocity.astype(float)
        va[:, 0] += rate * a.configuration.box[1] * a.particles.image[:, 1]
        vb[:, 0] += rate * b.configuration.box[1] * b.particles.image[:, 1]
        step = ub - ua
        assert np.abs(step).max() < 1.0  # no jump of a box length at crossings or flips
        np.testing.assert_allclose(step, 0.5 * (va + vb) * dt, atol=0.01)
        # positions stay in the (tilted) box
        s_x = (b.particles.position[:, 0] - b.configuration.box[3] * b.particles.position[:, 1]) / 16.0
        assert np.all(np.abs(s_x) <= 0.5 + 1e-6)


def test_boxshear_tilts_the_box_and_nothing_else(tmp_path, seed):
    """deformer "boxshear" (the authors' HOOMD BoxShear): the same tilt and flips as Lees-Edwards, but a particle
    crossing a y face keeps its velocity (no remap) and the implicit solvent is at rest."""
    # a hot ideal gas, so that many particles cross the y faces in 1.3 time units
    sc, res = _sheared(tmp_path, seed, **{"interactions.morse": False, "interactions.contact": False,
                                          "interactions.kT": 20.0,
                                          "protocol.shear": {"strain": 2.6, "rate": 2.0, "deformer": "boxshear"}})
    frames = [f for f in _frames(res.trajectory) if f.log["gelnet/shear_rate"][0] > 0]
    xy = np.array([f.configuration.box[3] for f in frames])
    assert np.sum(np.diff(xy) < -0.5) == 3
    dt = 10 * sc.protocol.dt
    rate, Ly = 2.0, 16.0
    crossed = 0
    for a, b in zip(frames[:-1], frames[1:]):
        ua, ub = _unwrapped(a), _unwrapped(b)
        va, vb = a.particles.velocity.astype(float), b.particles.velocity.astype(float)
        cross = a.particles.image[:, 1] != b.particles.image[:, 1]
        crossed += int(cross.sum())
        # a crossing keeps v_x (Lees-Edwards would remap it by -+ rate Ly = -+32)
        assert np.all(np.abs(vb[cross, 0] - va[cross, 0]) < 4.0)
        # elsewhere the image-unwrapped x moves with v plus the image's tilt velocity n_y rate Ly
        stay = ~cross
        step = 0.5 * (va + vb) * dt
        step[:, 0] += rate * Ly * a.particles.image[:, 1] * dt
        np.testing.assert_allclose((ub - ua)[stay], step[stay], atol=0.05)
    assert crossed >= 3
    # the drag pulls towards rest: the affine kick at the start decays (Lees-Edwards keeps the profile)
    late = frames[-1]
    y = late.particles.position[:, 1].astype(float)
    v0 = frames[0].particles.velocity[:, 0].astype(float)
    assert abs(np.polyfit(y, late.particles.velocity[:, 0].astype(float), 1)[0]) < 0.6 * abs(
        np.polyfit(frames[0].particles.position[:, 1].astype(float), v0, 1)[0])


def test_sheared_suspension_has_positive_stress_and_linear_profile(tmp_path, seed):
    sc, res = _sheared(tmp_path, seed, **{"system.phi": 0.3, "interactions.morse": False,
                                          "protocol.shear": {"strain": 3.0, "rate": 1.0}})
    logs = [f for f in _frames(res.log) if f.log["gelnet/strain"][0] > 0.5]
    sxy = np.array([-f.log[PT][1] for f in logs])
    np.testing.assert_allclose(sxy, [f.log["gelnet/shear_stress"][0] for f in logs])
    assert sxy.mean() > 4 * sxy.std() / np.sqrt(len(sxy) / 10)  # positive, well outside the noise
    # streaming profile: <v_x>(y) = rate * y
    frames = [f for f in _frames(res.trajectory) if f.log["gelnet/strain"][0] > 0.5]
    y = np.concatenate([f.particles.position[:, 1] for f in frames]).astype(float)
    vx = np.concatenate([f.particles.velocity[:, 0] for f in frames]).astype(float)
    slope = np.polyfit(y, vx, 1)[0]
    assert slope == pytest.approx(1.0, rel=0.05)


def _resume_scene(seed):
    return tiny(**{"protocol.seed": seed % 2**31, "protocol.equilibrate": 0.2, "protocol.gelate": 1.0,
                   "protocol.shear": {"strain": 0.6, "rate": 1.0, "kappa": 10.0}, "interactions.lubrication": True,
                   "output.frame_period": 200, "output.log_period": 50, "output.checkpoint_period": 300,
                   "output.shear_frame_period": 100})


def _assert_same_run(a, b):
    fa, fb = _frames(a.trajectory), _frames(b.trajectory)
    assert len(fa) == len(fb)
    for x, y in zip(fa, fb):
        assert x.configuration.step == y.configuration.step
        np.testing.assert_array_equal(x.configuration.box, y.configuration.box)
        for name in ("position", "velocity", "image", "typeid", "diameter"):
            np.testing.assert_array_equal(getattr(x.particles, name), getattr(y.particles, name))
        for key in x.log:
            np.testing.assert_array_equal(x.log[key], y.log[key])
    la, lb = _frames(a.log), _frames(b.log)
    assert [f.configuration.step for f in la] == [f.configuration.step for f in lb]
    for x, y in zip(la, lb):
        for key in x.log:
            np.testing.assert_array_equal(x.log[key], y.log[key])
    with np.load(a.directory / "checkpoint.npz") as ca, np.load(b.directory / "checkpoint.npz") as cb:
        for key in ("pos", "vel", "force", "image", "box", "state", "pi", "pj"):
            np.testing.assert_array_equal(ca[key], cb[key])


def test_resume_after_kill_continues_bit_for_bit(tmp_path, seed, monkeypatch):
    sc = _resume_scene(seed)
    ref = gs.run(sc, out=tmp_path / "ref")
    out = tmp_path / "killed"
    # killed after frames/logs were written past the last checkpoint (600), at a stage end before its
    # checkpoint (1200), and inside the shear stage (1350)
    for kill_at, resume in ((700, False), (1200, True), (1350, True)):
        monkeypatch.setattr(base, "_KILL_AT", kill_at)
        with pytest.raises(_Killed):
            gs.run(sc, out=out, resume=resume)
    monkeypatch.setattr(base, "_KILL_AT", None)
    res = gs.run(sc, out=out, resume=True)
    assert res.resumed and res.n_steps == ref.n_steps
    _assert_same_run(ref, res)
    # a finished run resumes to nothing
    again = gs.run(sc, out=out, resume=True)
    assert again.n_steps == ref.n_steps


def test_existing_run_is_not_overwritten(tmp_path):
    sc = tiny(**{"protocol.gelate": 0.05})
    gs.run(sc, out=tmp_path / "r")
    with pytest.raises(gs.SimulationError, match="already holds a run"):
        gs.run(sc, out=tmp_path / "r")
    with pytest.raises(gs.SimulationError, match="holds run"):
        gs.run(sc.replace(**{"protocol.seed": 99}), out=tmp_path / "r", resume=True)


def test_output_is_hoomd_schema_and_scene_is_written(tmp_path):
    sc = tiny(**{"protocol.gelate": 0.5})
    res = gs.run(sc, out=tmp_path / "r")
    assert gs.Scene.from_toml(res.scene_file).run_id == sc.run_id
    f = _frames(res.trajectory)[-1]
    assert f.particles.types == ["S", "L"]
    assert f.particles.N == sc.system.n_colloids
    np.testing.assert_array_equal(np.unique(f.particles.diameter), [2.0, 4.0])
    assert f.log[PT].shape == (6,)
    assert "gelnet/strain" in f.log
    assert f.configuration.step == 700
    assert np.all(np.abs(f.particles.position) <= 8.0)


def test_quick_gelation_forms_bonds(tmp_path, seed):
    sc = tiny(**{"protocol.seed": seed % 2**31, "protocol.gelate": 20.0, "output.frame_period": 5000})
    res = gs.run(sc, out=tmp_path / "gel")
    frames = _frames(res.trajectory)

    def frame(f):
        return gelnet.Frame(f.particles.position.astype(float), f.particles.diameter / 2,
                            gelnet.Box(*f.configuration.box[:4]))

    first = gs.gel_summary(frame(frames[0]))
    last = gs.gel_summary(frame(frames[-1]))
    assert first.mean_coordination < 0.4
    assert last.mean_coordination > 0.5  # 12 seeds: 0.98 +- 0.12 at t = 20
    net = gelnet.topology.contact_network(frame(frames[-1]), delta=0.05)
    # bonded pairs sit in the Morse well held off by the contact repulsion (float32 positions)
    assert np.median(net.h) < 0.02 and net.h.min() > -0.01


@pytest.mark.slow
def test_reduced_demo_percolates_with_coordination_4_to_8(tmp_path):
    sc = gs.load_scene("demo").replace(**{"system.L": 30.0})
    res = gs.run(sc, out=tmp_path / "demo")
    f = _frames(res.trajectory)[-1]
    s = gs.gel_summary(gelnet.Frame(f.particles.position.astype(float), f.particles.diameter / 2,
                                    gelnet.Box(*f.configuration.box[:4])))
    assert s.percolates
    assert 4.0 <= s.mean_coordination <= 8.0


def test_contact_stability_number_and_warning(tmp_path):
    from gelnet.sim import contact_stability

    sc = tiny()
    # S-L pair: k = 3 f_c s^3 / delta_c with s = 1.5, reduced mass of 12.57 and 100.5
    mS, mL = 3 * 4 / 3 * np.pi, 3 * 4 / 3 * np.pi * 8
    k = 3 * 1000.0 * 1.5**3 / 1e-3
    assert contact_stability(sc) == pytest.approx(np.sqrt(k * (mS + mL) / (mS * mL)) * 1e-3)
    assert 0.9 < contact_stability(sc) < 1.0
    fast = sc.replace(**{"protocol.dt": 0.002, "protocol.gelate": 0.01, "protocol.equilibrate": 0.0})
    with pytest.warns(gelnet.errors.GelnetWarning, match="omega dt"):
        gs.run(fast, out=tmp_path / "fast")


@pytest.mark.slow
def test_resume_after_a_real_sigkill(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    sc = _resume_scene(1).replace(**{"protocol.gelate": 20.0, "output.checkpoint_period": 2000})
    path = sc.write(tmp_path / "scene.toml")
    ref = gs.run(sc, out=tmp_path / "ref")
    out = tmp_path / "killed"
    code = f"import gelnet.sim as gs; gs.run(gs.load_scene({str(path)!r}), out={str(out)!r})"
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            ck = out / "checkpoint.npz"
            if ck.exists():
                with np.load(ck) as z:
                    if int(z["step"]) >= 4000:
                        break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    res = gs.run(sc, out=out, resume=True)
    assert res.resumed
    _assert_same_run(ref, res)


def test_gelnet_io_reads_the_engine_output(tmp_path, seed):
    sc, res = _sheared(tmp_path, seed, **{"protocol.shear": {"strain": 0.7, "rate": 2.0}})
    frame = gelnet.io.read_frame(res.trajectory, index=-1)
    raw = _frames(res.trajectory)[-1]
    assert frame.n_particles == sc.system.n_colloids
    assert frame.strain == pytest.approx(raw.log["gelnet/strain"][0])
    assert frame.strain == pytest.approx(0.7, abs=3e-3)
    assert frame.box.xy == pytest.approx(raw.configuration.box[3]) and frame.box.xy < 0  # flipped at 0.5
    np.testing.assert_array_equal(np.unique(frame.radii), [1.0, 2.0])
    np.testing.assert_allclose(frame.unwrapped_positions, _unwrapped(raw), atol=1e-4)
    with gelnet.io.open(res.trajectory) as traj:
        assert len(traj) == len(_frames(res.trajectory))


def test_pair_list_stays_complete_through_shear_and_flips(tmp_path, seed):
    from gelnet.sim import _reference as R
    from gelnet.sim import stages
    from gelnet.sim.protocol import build_system, pair_table

    sc, res = _sheared(tmp_path, seed, **{"protocol.shear": {"strain": 1.3, "rate": 2.0, "kappa": 10.0}})
    st = stages(sc)[-1]
    tab, _ = pair_table(sc, st)
    s = build_system(sc)
    with np.load(res.directory / "checkpoint.npz") as ck:
        assert ck["state"][5] >= 1  # at least one tilt flip happened
        have = set(zip(np.minimum(ck["pi"], ck["pj"]).tolist(), np.maximum(ck["pi"], ck["pj"]).tolist()))
        i, j = R.build_pairs(ck["pos"], s["typ"], s["radii"], ck["box"], tab, 0.0)
    need = set(zip(i.tolist(), j.tolist()))
    assert need and need <= have


def test_relax_stage_runs_at_the_shear_kappa_before_the_shear(tmp_path):
    sc = tiny(**{"protocol.shear": {"strain": 0.1, "rate": 1.0, "kappa": 10.0, "relax": 0.3},
                 "output.log_period": 50})
    st = gs.stages(sc)
    assert [s.name for s in st] == ["equilibrate", "gelate", "relax", "shear"]
    relax, shear = st[2], st[3]
    assert (relax.kappa, relax.rate, relax.n_steps) == (10.0, 0.0, 300)
    assert (shear.kappa, shear.rate) == (10.0, 1.0)
    res = gs.run(sc, out=tmp_path / "run")
    logs = _frames(res.log)
    stage = np.array([f.log["gelnet/stage"][0] for f in logs])
    kappa = np.array([f.log["gelnet/kappa"][0] for f in logs])
    strain = np.array([f.log["gelnet/strain"][0] for f in logs])
    assert set(kappa[stage == 2]) == {10.0} and np.all(strain[stage == 2] == 0.0)
    assert strain[-1] == pytest.approx(0.1, abs=1e-3)


def test_progress_lines_name_the_scene_and_seed(tmp_path, monkeypatch, capsys):
    """Runs side by side (gelnet reproduce) interleave their progress lines: each says whose it is."""
    import types

    clock = iter(range(0, 10**6, 3))  # every call 3 s later: every step passes the 2-s print interval
    monkeypatch.setattr(base, "time", types.SimpleNamespace(perf_counter=lambda: float(next(clock))))
    sc = tiny(**{"protocol.seed": 7})
    gs.run(sc, out=tmp_path / "p", progress=True)
    lines = [x for x in capsys.readouterr().err.splitlines() if "steps/s" in x]
    assert lines and all(x.startswith(f"[gelnet simulate {sc.name} seed 7] ") for x in lines)


def test_resuming_a_finished_run_touches_nothing(tmp_path):
    """A finished run resumed (gelnet reproduce reruns, ``--resume`` again) returns its result without opening a file
    for writing: the trajectory keeps its mtime (the analysis cache key) and run.json its wall time."""
    import json
    import os

    sc = tiny(**{"protocol.gelate": 0.2})
    out = tmp_path / "r"
    first = gs.run(sc, out=out)
    files = [out / n for n in ("trajectory.gsd", "log.gsd", "run.json", "checkpoint.npz", "scene.toml")]
    before = {f: (os.stat(f).st_mtime_ns, f.read_bytes()) for f in files}
    again = gs.run(sc, out=out, resume=True)
    assert {f: (os.stat(f).st_mtime_ns, f.read_bytes()) for f in files} == before
    assert again.resumed and again.n_steps == first.n_steps and again.trajectory == first.trajectory
    assert again.n_particles == first.n_particles and again.n_colloids == first.n_colloids
    wall = json.loads((out / "run.json").read_text())["wall_time_s"]
    assert wall > 0 and again.wall_time == pytest.approx(wall)
    # another scene's run is still refused
    with pytest.raises(gs.SimulationError, match="holds run"):
        gs.run(sc.replace(**{"protocol.seed": 99}), out=out, resume=True)


@pytest.mark.filterwarnings("ignore::gelnet.errors.GelnetWarning")
def test_a_blown_up_integration_stops_with_an_error_not_a_hang(tmp_path):
    """kT = 1e6 throws colloids many boxes per step: the wrap loops never ended (NaN/inf positions) and the run hung.
    It must stop at the first such step with SimulationError."""
    sc = tiny(**{"interactions.kT": 1e6, "protocol.equilibrate": 0.0, "protocol.gelate": 0.2})
    with pytest.raises(gs.SimulationError, match="became unstable at step"):
        gs.run(sc, out=tmp_path / "run", progress=False)
