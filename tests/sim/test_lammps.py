"""The LAMMPS engine: translation of the CM-DPD law (no LAMMPS needed), forces against the embedded engine's
numpy reference, and short physics runs through LAMMPS (skipped with a reason where the wheel is missing)."""

import math

import gsd.hoomd
import numpy as np
import pytest

import gelnet.sim as gs
from gelnet.box import Box
from gelnet.sim.engines import lammps_script as LS
from gelnet.sim import _reference as R
from gelnet.sim import Stage, stages
from gelnet.sim.engines import base
from gelnet.sim.engines.base import _Killed
from gelnet.sim.engines.embedded import pair_forces_on as embedded_pair_forces_on
from gelnet.sim.protocol import build_system, pair_table

from .conftest import tiny


def _lammps_ok():
    try:
        from gelnet.sim.engines.lammps import lammps_available
    except ImportError as exc:  # pragma: no cover
        return False, str(exc)
    return lammps_available()


_OK, _WHY = _lammps_ok()
needs_lammps = pytest.mark.skipif(not _OK, reason=f"LAMMPS engine unavailable: {_WHY} (pip install 'gelnet[lammps]')")


def _explicit(**extra):
    d = {"fidelity": "explicit", "system": {"L": 20.0, "solvent": True}, "interactions": {"dpd": True}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return gs.Scene.from_dict(d)


# ---------------------------------------------------------------------- translation (no LAMMPS)
def test_dpd_rescaling_to_centre_distance_reproduces_the_law_on_h():
    sc = _explicit()
    st = stages(sc)[1]
    kT, rc = 0.1, 1.0
    terms = {(t.ti, t.tj): t for t in LS.pair_terms(sc, st)}
    for (ti, tj), t in terms.items():
        a = [1.0, 2.0, 0.0]
        ai, aj = a[ti], a[tj]
        D = ai + aj
        if ti < 2 and tj < 2:  # colloid-colloid: dissipation only, r_c = 1 on h
            A, g, rch = 0.0, 4.5, rc
        else:
            ac = max(ai, aj)
            rsc = (rc**3 + ac**3) ** (1 / 3)
            A, g, rch = 25 * kT / rsc, 4.5, rsc - ac
        R_ = D + rch
        s = R_ / rch
        Ap, gp, Rc = t.dpd
        assert Rc == pytest.approx(R_, rel=1e-14)
        assert Ap == pytest.approx(s * A, rel=1e-14, abs=0)
        assert gp == pytest.approx(s * s * g, rel=1e-14)
        # LAMMPS weight 1 - r/R times A' equals A (1 - h / r_c,h) at any r < R, overlaps included
        for h in (-0.3 * max(D, 0.1), 0.0, 0.3 * rch, 0.99 * rch):
            r = D + h
            wl = 1 - r / Rc
            w = 1 - h / rch
            assert Ap * wl == pytest.approx(A * w, abs=1e-13)
            assert gp * wl**2 == pytest.approx(g * w**2, rel=1e-12)
    # the colloid-solvent cutoffs on h of the issue: 0.260 (a = 1) and 0.080 (a = 2)
    assert terms[(0, 2)].dpd[2] - 1.0 == pytest.approx(0.260, abs=5e-4)
    assert terms[(1, 2)].dpd[2] - 2.0 == pytest.approx(0.080, abs=5e-4)


def test_morse_and_contact_terms_and_the_stage_switches():
    sc = tiny()
    st0, st1 = stages(sc)[:2]
    t0 = {(t.ti, t.tj): t for t in LS.pair_terms(sc, st0)}
    t1 = {(t.ti, t.tj): t for t in LS.pair_terms(sc, st1)}
    assert all(t.morse is None for t in t0.values())  # D0 = 0 while equilibrating
    for (ti, tj), t in t1.items():
        D = [1.0, 2.0][ti] + [1.0, 2.0][tj]
        D0, al, r0, cut = t.morse
        assert (D0, al, r0) == pytest.approx((1.2 * D / 2, 60.0, D))
        assert cut == pytest.approx(D + 6 / 60)
        assert t.contact[1] == pytest.approx(D + 1e-3)
        assert t.dpd is None
    cmds = LS.pair_commands(sc, st1, table_file="x.table")
    assert cmds[0] == f"pair_style hybrid/overlay morse 4.1 table linear {LS.TABLE_POINTS}"
    assert sum(c.startswith("pair_coeff") for c in cmds) == 6


def test_lubrication_is_refused_unless_dropped():
    sc = tiny(**{"interactions.lubrication": True})
    with pytest.raises(LS.LubricationUnsupportedError, match="CM-DPD without squeeze lubrication"):
        LS.pair_terms(sc, stages(sc)[1])
    terms = LS.pair_terms(sc, stages(sc)[1], drop_lubrication=True)
    assert all(t.morse is not None for t in terms)


def test_contact_table_is_the_exact_law_and_its_energy():
    sc = tiny()
    text = LS.contact_table_text(sc, stages(sc)[1], points=20001)
    sections = text.split("CONTACT_")[1:]
    assert [s.split("\n")[0] for s in sections] == ["1_1", "1_2", "2_2"]
    for sec, (D, s3) in zip(sections, [(2.0, 1.0), (3.0, 1.5**3), (4.0, 8.0)]):
        rows = np.array([list(map(float, line.split())) for line in sec.strip().split("\n")[3:]])
        assert rows.shape == (20001, 4)
        r, e, f = rows[:, 1], rows[:, 2], rows[:, 3]
        np.testing.assert_allclose(np.diff(r**2), (r[-1] ** 2 - r[0] ** 2) / 20000, rtol=1e-6)  # RSQ spacing
        h = r - D
        want = np.where(h > 0, 1000 * s3 * (1 - h / 1e-3) ** 3, 1000 * s3 * (1 - h))
        np.testing.assert_allclose(f, want, rtol=1e-13, atol=1e-9)
        # f = -dE/dr (central differences of the tabulated energy on the smooth branches)
        mid = slice(1, -1)
        fd = -(e[2:] - e[:-2]) / (r[2:] - r[:-2])
        smooth = np.abs(h[mid]) > 2 * (r[1] - r[0])
        np.testing.assert_allclose(fd[smooth], f[mid][smooth], rtol=2e-3, atol=5e-5 * f.max())
        assert r[0] == pytest.approx(D - LS.TABLE_DEPTH) and r[-1] == D + 1e-3


def test_langevin_damping_is_stokes_per_type_and_box_corner_is_hoomds():
    sc = tiny()
    st = stages(sc)[1]
    damp = LS.langevin_damping(sc, st)
    for a, d in zip((1.0, 2.0), damp):
        assert d == pytest.approx(3 * 4 / 3 * math.pi * a**3 / (6 * math.pi * 0.3 * a))
    cmds = LS.stage_fix_commands(sc, st, seed=3, shear=False)
    assert any(c.startswith("fix lang all langevin 0.1 0.1 2.222") and c.endswith("scale 2 4.0") for c in cmds)
    sh = LS.stage_fix_commands(sc, Stage("shear", 10, 0.1, 1.2, 10.0, 0.7), seed=3, shear=True)
    assert "fix lees all deform 1 xy erate 0.7 remap v flip yes" in sh
    assert "compute tcur all temp/deform" in sh and "fix_modify lang temp tcur" in sh
    assert LS.langevin_damping(_explicit(), stages(_explicit())[1]) is None
    box = Box(10.0, 12.0, 14.0, 0.3, 0.1, -0.2)
    xlo, xhi, ylo, yhi, zlo, zhi, xy, xz, yz = LS.lammps_box(box)
    np.testing.assert_allclose([xlo, ylo, zlo], box.cartesian([[-0.5, -0.5, -0.5]])[0], atol=1e-12)
    assert (xhi - xlo, yhi - ylo, zhi - zlo, xy, xz, yz) == pytest.approx((10, 12, 14, 3.6, 1.4, -2.8))


# ---------------------------------------------------------------------- forces through LAMMPS
def _reference_forces(scene, st, pos, typ, box, vel):
    tab, prm = pair_table(scene, st)
    prm = prm.copy()
    prm[3] = 0.0  # kT = 0: no noise
    radii = build_system(scene)["a_type"][typ]
    b = np.array([box.Lx, box.Ly, box.Lz, box.xy])
    pi, pj = R.build_pairs(pos, typ, radii, b, tab, 0.0)
    f = np.zeros_like(pos)
    w = np.zeros(6)
    R.pair_forces(pos, vel, typ, radii, pi, pj, b, tab, prm, 1, 1, f, w, st.rate)
    return f, w, len(pi)


def _configuration(scene, box, rng, n_dimers=8, n_beads=0):
    """Colloid dimers at gaps from -0.01 (overlap) through the contact range to beyond the Morse cutoff."""
    a = build_system(scene)["a_type"]
    typc = rng.integers(0, 2, 2 * n_dimers)
    ai, aj = a[typc[0::2]], a[typc[1::2]]
    cen = gs.random_placement(box.Lx, (ai + aj + 0.12) / 2 + np.maximum(ai, aj), seed=rng)
    pos = np.empty((2 * n_dimers, 3))
    for k in range(n_dimers):
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        h = [rng.uniform(-0.01, 0.0), rng.uniform(0, 1e-3), rng.uniform(1e-3, 0.12)][k % 3]
        pos[2 * k] = cen[k] + (ai[k] + aj[k] + h) / 2 * e
        pos[2 * k + 1] = cen[k] - (ai[k] + aj[k] + h) / 2 * e
    while True:  # drop colloids overlapping an image across the tilted faces
        d = box.minimum_image(pos[:, None, :] - pos[None, :, :])
        hh = np.linalg.norm(d, axis=-1) - a[typc][:, None] - a[typc][None, :]
        np.fill_diagonal(hh, 1.0)
        bad = np.argwhere(hh < -0.0101)
        if not len(bad):
            break
        keep = np.ones(len(pos), bool)
        keep[bad[0, 0]] = False
        pos, typc = pos[keep], typc[keep]
    typ = typc
    if n_beads:
        pos = np.r_[pos, rng.uniform(-box.Lx / 2, box.Lx / 2, (n_beads, 3))]
        typ = np.r_[typc, np.full(n_beads, 2)]
    return box.wrap(pos), typ


@needs_lammps
@pytest.mark.parametrize("fidelity", ["implicit", "explicit"])
def test_forces_match_the_embedded_law_on_random_tilted_configurations(fidelity, rng):
    from gelnet.sim.engines.lammps import pair_forces_on

    shear = {"protocol": {"shear": {"strain": 1.0, "rate": 0.5}}}
    sc = _explicit(**shear) if fidelity == "explicit" else gs.Scene.from_dict({"system": {"L": 20.0}, **shear})
    box = Box(20.0, 20.0, 20.0, rng.uniform(-0.5, 0.5))
    for st in stages(sc):
        pos, typ = _configuration(sc, box, rng, n_beads=300 if fidelity == "explicit" else 0)
        vel = rng.normal(size=pos.shape)
        fr, wr, npairs = _reference_forces(sc, st, pos, typ, box, vel)
        assert npairs > 0
        scale = np.abs(fr).max()
        # the embedded engine's own kernels on the same configuration (the engine-vs-LAMMPS comparison)
        fe, we = embedded_pair_forces_on(sc, st, pos, typ, box, vel=vel)
        assert np.abs(fe - fr).max() <= 1e-10 * scale and np.abs(we - wr).max() <= 1e-10 * np.abs(wr).max()
        # "table": LAMMPS interpolates the contact table linearly in r^2, an approximation of the exact law whose
        # error on the overlap branch grows as dr^2 / r (contact_table_text); one seed reached 1.4e-7 of the
        # largest force (2026-12-17), so 3e-7. "lepton" (the exact expression) checks the translation itself.
        for contact, tol in (("table", 3e-7), ("lepton", 1e-10)):
            if contact == "table" and st.name == "equilibrate":
                continue  # the same contact table as "gelate"; saves a table read
            f, w = pair_forces_on(sc, st, pos, typ, box, vel=vel, contact=contact)
            assert np.abs(f - fe).max() <= tol * scale, (st.name, contact)
            assert np.abs(w - we).max() <= tol * np.abs(we).max(), (st.name, contact)
            assert np.abs(f - fr).max() <= tol * scale, (st.name, contact)


@needs_lammps
def test_two_particle_forces_against_the_formulas():
    from gelnet.sim.engines.lammps import pair_forces_on

    sc = tiny()
    st = stages(sc)[1]
    box = Box.cube(16.0)
    e = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for ti, tj in ((0, 0), (0, 1), (1, 1)):
        a = [1.0, 2.0]
        D = a[ti] + a[tj]
        for h in (-0.01, -1e-4, 3e-4, 9e-4, 0.004, 0.05, 0.099, 0.11):
            pos = np.array([[0.1, 0.2, 0.3] + (D + h) * e, [0.1, 0.2, 0.3]])
            f, w = pair_forces_on(sc, st, pos, np.array([ti, tj]), box, contact="lepton")
            U0 = 1.2 * D / 2
            fm = 2 * 60 * U0 * (math.exp(-120 * h) - math.exp(-60 * h)) if h < 0.1 else 0.0
            s3 = (D / 2) ** 3
            fc = 1000 * s3 * ((1 - h) if h <= 0 else ((1 - h / 1e-3) ** 3 if h < 1e-3 else 0.0))
            np.testing.assert_allclose(f[0], (fm + fc) * e, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(f[1], -f[0], rtol=1e-14, atol=1e-14)
            W = (D + h) * (fm + fc) * np.outer(e, e)
            np.testing.assert_allclose(w, W[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]], rtol=1e-9, atol=1e-9)


@needs_lammps
def test_lammps_forces_refuse_lubrication():
    from gelnet.sim.engines.lammps import pair_forces_on

    sc = tiny(**{"interactions.lubrication": True})
    with pytest.raises(LS.LubricationUnsupportedError, match="without squeeze lubrication"):
        pair_forces_on(sc, stages(sc)[1], np.zeros((1, 3)), np.zeros(1, int), Box.cube(16.0))
    with pytest.raises(LS.LubricationUnsupportedError):
        gs.run(sc, engine="lammps", out="unused-never-created")


# ---------------------------------------------------------------------- runs through LAMMPS
def _frames(path):
    with gsd.hoomd.open(str(path)) as f:
        return list(f)


@needs_lammps
def test_langevin_bath_has_stokes_friction_per_type():
    from gelnet.sim.engines import lammps as LM

    sc = gs.Scene.from_dict({"system": {"L": 20.0}})
    st = Stage("gelate", 1000, 0.0, 0.0, 60.0, 0.0)
    lmp = LM._new_lammps()
    try:
        box = Box.cube(20.0)
        LM._start(lmp, sc, box)
        LM._create_atoms(lmp, box, np.array([[0.0, 0, 0], [5.0, 5, 5]]), [0, 1], np.array([[1.0, 0, 0], [1.0, 0, 0]]))
        LM._cmd(lmp, ["pair_style zero 5.0", "pair_coeff * *", "timestep 0.001"])
        LM._cmd(lmp, LS.stage_fix_commands(sc, st, seed=5, shear=False))
        LM._cmd(lmp, "run 1000")
        v = LM._gather(lmp, "v", 1, 3)[:, 0]
    finally:
        lmp.close()
    for k, a in enumerate((1.0, 2.0)):
        rate = 6 * math.pi * 0.3 * a / sc.system.colloid_mass(a)
        assert v[k] == pytest.approx(math.exp(-rate * 1.0), rel=2e-4)


@needs_lammps
def test_same_start_as_embedded_and_hoomd_schema(tmp_path):
    sc = tiny(**{"protocol.equilibrate": 0.05, "protocol.gelate": 0.05})
    a = gs.run(sc, out=tmp_path / "emb")
    b = gs.run(sc, out=tmp_path / "lmp", engine="lammps")
    fa, fb = _frames(a.trajectory), _frames(b.trajectory)
    assert len(fa) == len(fb)
    np.testing.assert_array_equal(fa[0].particles.position, fb[0].particles.position)
    np.testing.assert_array_equal(fa[0].particles.velocity, fb[0].particles.velocity)
    assert fb[0].particles.types == ["S", "L"]
    np.testing.assert_array_equal(fa[0].particles.diameter, fb[0].particles.diameter)
    for key in fa[-1].log:
        assert key in fb[-1].log, key
    assert gs.Scene.from_toml(b.scene_file).run_id == sc.run_id
    # placement and velocities equal: the first potential energies and pressures agree closely
    la, lb = fa[0].log, fb[0].log
    np.testing.assert_allclose(lb["md/compute/ThermodynamicQuantities/potential_energy"],
                               la["md/compute/ThermodynamicQuantities/potential_energy"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(lb["md/compute/ThermodynamicQuantities/pressure_tensor"],
                               la["md/compute/ThermodynamicQuantities/pressure_tensor"], rtol=1e-6, atol=1e-9)


def _dpd_fluid(**protocol):
    """One colloid (a = 0.5) in ~1,000 DPD beads; the beads start on a jittered lattice, a Langevin bath
    equilibrates them, then the DPD thermostat alone (as tests/sim/test_explicit.py)."""
    p = {"seed": 4, "equilibrate": 1.5, "gelate": 1.0}
    p.update(protocol)
    return gs.Scene.from_dict({
        "name": "dpd-fluid", "fidelity": "explicit",
        "system": {"L": 7.0, "phi": 0.0016, "large_fraction": 0.0, "a_small": 0.5, "solvent": True},
        "interactions": {"dpd": True}, "protocol": p,
        "output": {"frame_period": 500, "log_period": 20, "checkpoint_period": 100_000},
    })


@pytest.mark.slow  # CI time (issue 13 added the HOOMD suites): kept under -m slow
@needs_lammps
def test_dpd_fluid_holds_kT_and_conserves_momentum(tmp_path):
    sc = _dpd_fluid()
    res = gs.run(sc, out=tmp_path / "r", engine="lammps")
    logs = [f for f in _frames(res.log) if int(f.log["gelnet/stage"][0]) == 1]
    T = np.array([f.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0] for f in logs])
    # ~1,000 beads over 1 time unit: the embedded engine measured 0.1006 +- 0.0017 over 10 seeds
    assert abs(T.mean() / 0.1 - 1) < 0.05
    P = np.array([f.log["gelnet/momentum"] for f in logs])
    thermal = math.sqrt(res.n_particles * 0.1)
    assert np.abs(P - P[0]).max() < 1e-9 * thermal


@pytest.mark.slow  # CI time (issue 13 added the HOOMD suites): kept under -m slow
@needs_lammps
def test_sheared_dpd_fluid_has_positive_stress_and_flips(tmp_path):
    sc = _dpd_fluid(equilibrate=0.5, gelate=0.2, shear={"strain": 1.2, "rate": 1.5})
    res = gs.run(sc, out=tmp_path / "r", engine="lammps")
    logs = [f for f in _frames(res.log) if int(f.log["gelnet/stage"][0]) == 2]
    sxy = np.array([f.log["gelnet/shear_stress"][0] for f in logs])
    strain = np.array([f.log["gelnet/strain"][0] for f in logs])
    tilt = np.array([f.configuration.box[3] for f in logs])
    assert sxy[len(sxy) // 4:].mean() > 0
    np.testing.assert_allclose(strain, 1.5 * 1e-3 * (np.array([f.configuration.step for f in logs]) - 700), atol=1e-9)
    assert np.all(np.abs(tilt) <= 0.5 + 1e-9) and tilt.min() < -0.3  # flipped once, HOOMD's [-1/2, 1/2]
    d = strain - tilt
    np.testing.assert_allclose(d - np.round(d), 0.0, atol=1e-6)  # tilt = strain modulo flips
    T = np.array([f.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0] for f in logs])
    # the streaming profile is removed from the kinetic temperature (else T ~ m (rate L)^2 / 12 ~ 9); what is left
    # rises by viscous heating at this rate, the same in both engines (measured: 0.138 here, 0.134 embedded at the end)
    assert 0.09 < T.mean() < 0.16


def _contacts(frame, delta):
    box = Box(*frame.configuration.box)
    pos = frame.particles.position.astype(np.float64)
    a = frame.particles.diameter.astype(np.float64) / 2
    d = box.minimum_image(pos[:, None, :] - pos[None, :, :])
    h = np.linalg.norm(d, axis=-1) - a[:, None] - a[None, :]
    iu = np.triu_indices(len(pos), 1)
    return int(np.sum(h[iu] < delta)), float(h[iu].min())


@needs_lammps
def test_short_implicit_gelation_forms_bonds(tmp_path):
    sc = tiny(**{"protocol.gelate": 10.0, "output.frame_period": 2000, "output.log_period": 1000})
    res = gs.run(sc, out=tmp_path / "r", engine="lammps")
    fr = _frames(res.trajectory)
    n0, _ = _contacts(fr[0], 3 / 60)
    n1, hmin = _contacts(fr[-1], 3 / 60)
    assert n1 > n0 + 15  # measured: 4 -> 36 bonds among 110 colloids in 10 time units
    assert hmin > -0.005  # bonded pairs are held off by the contact repulsion


@pytest.mark.slow
@needs_lammps
def test_gelation_forms_as_many_bonds_as_the_embedded_engine(tmp_path):
    sc = tiny(**{"protocol.gelate": 10.0, "output.frame_period": 2000, "output.log_period": 1000})
    n1, _ = _contacts(_frames(gs.run(sc, out=tmp_path / "r", engine="lammps").trajectory)[-1], 3 / 60)
    ne, _ = _contacts(_frames(gs.run(sc, out=tmp_path / "e").trajectory)[-1], 3 / 60)
    assert 0.5 < n1 / ne < 2.0  # the same start and law (measured 36 vs ~35)


@needs_lammps
def test_resume_after_a_kill(tmp_path, monkeypatch):
    from gelnet.sim.engines.lammps import run_lammps

    sc = tiny(**{"protocol.gelate": 1.0, "protocol.shear": {"strain": 0.4, "rate": 0.5},
                 "output.checkpoint_period": 300})
    full = run_lammps(sc, out=tmp_path / "full")
    monkeypatch.setattr(base, "_KILL_AT", 1400)
    with pytest.raises(_Killed):
        run_lammps(sc, out=tmp_path / "cut")
    monkeypatch.setattr(base, "_KILL_AT", None)
    with pytest.raises(gs.SimulationError, match="already holds"):
        run_lammps(sc, out=tmp_path / "cut")
    res = run_lammps(sc, out=tmp_path / "cut", resume=True)
    assert res.resumed and res.n_steps == full.n_steps
    a, b = _frames(full.trajectory), _frames(res.trajectory)
    assert [f.configuration.step for f in a] == [f.configuration.step for f in b]
    # before the last checkpoint (step 1200) the runs are the same LAMMPS trajectory, bit for bit
    for fa, fb in zip(a, b):
        if fa.configuration.step <= 1200:
            np.testing.assert_array_equal(fa.particles.position, fb.particles.position)
    # afterwards a statistically equivalent continuation (LAMMPS restarts do not hold the RNG state)
    la, lb = _frames(full.log), _frames(res.log)
    assert len(la) == len(lb)
    for key in ("gelnet/strain", "gelnet/stage"):
        np.testing.assert_allclose([f.log[key][0] for f in la], [f.log[key][0] for f in lb], atol=1e-9)
    np.testing.assert_allclose(b[-1].configuration.box, a[-1].configuration.box, atol=1e-9)
    Ta = np.mean([f.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0] for f in la[-8:]])
    Tb = np.mean([f.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0] for f in lb[-8:]])
    assert 0.5 < Tb / Ta < 2.0


@pytest.mark.slow  # CI time (issue 13 added the HOOMD suites): kept under -m slow
@needs_lammps
def test_two_mpi_ranks(tmp_path):
    from gelnet.sim.engines.lammps import mpiexec, run_lammps

    if mpiexec() is None:
        pytest.skip("no MPI launcher (mpiexec) found")
    sc = tiny(**{"protocol.equilibrate": 0.1, "protocol.gelate": 0.3})
    one = run_lammps(sc, out=tmp_path / "np1")
    two = run_lammps(sc, out=tmp_path / "np2", np=2, timeout=120)
    assert two.n_steps == one.n_steps
    a, b = _frames(one.trajectory), _frames(two.trajectory)
    assert len(a) == len(b)
    np.testing.assert_array_equal(a[0].particles.position, b[0].particles.position)
    import json

    assert json.loads((tmp_path / "np2" / "run.json").read_text())["np"] == 2
    # the same physics on two ranks: the final potential energies agree within thermal scatter
    ea = a[-1].log["md/compute/ThermodynamicQuantities/potential_energy"][0]
    eb = b[-1].log["md/compute/ThermodynamicQuantities/potential_energy"][0]
    assert abs(ea - eb) < 0.5 * abs(ea) + 5.0


@needs_lammps
def test_boxshear_is_refused_before_the_run_starts(tmp_path):
    from gelnet.errors import InvalidInputError

    sc = tiny(**{"protocol.shear": {"strain": 0.1, "rate": 0.5, "deformer": "boxshear"}})
    with pytest.raises(InvalidInputError, match="boxshear.*engine='embedded' or 'hoomd'"):
        gs.run(sc, engine="lammps", out=tmp_path / "r")
    assert not (tmp_path / "r").exists()  # refused before the directory is made
