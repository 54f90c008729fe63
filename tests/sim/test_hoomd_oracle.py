"""Cross-engine oracle: the embedded engine's pair forces and virial against the authors' HOOMD-blue build.

Random xy-tilted periodic boxes (the embedded engine's Lees-Edwards boxes) hold S-S, S-L and L-L colloid pairs
at gaps from overlap to the cutoff, solvent beads everywhere (colloid-solvent and solvent-solvent pairs, beads
inside colloids included), and random velocities. Each deterministic CM-DPD term is switched on alone in a
scene and the two engines' per-particle forces and total virial are compared to 1e-10 relative, through the two
engine interfaces (``gelnet.sim.engines.embedded.pair_forces_on`` and ``gelnet.sim.engines.hoomd.pair_forces_on``), so the
translation of a scene into HOOMD parameters is what is tested.

Where the authors' DPDMorse differs from gelnet's CM-DPD law, the mapping is applied and tested here, not hidden
(docs/sim.md, "The authors' build, measured"):

- at h <= 0 their colloid pairs feel the contact force only (or, with f_contact = 0, Morse only, with
  D0 = 10 sys_kT where D0 = 0): gelnet's Morse, drag and lubrication of each overlapping pair (computed by the
  embedded engine on that pair alone) are taken out of gelnet's forces and their overlap law put in;
- their virial leaves out the contact force: gelnet's contact virial is taken out;
- their squeeze prefactor is 1.178225 (3 pi / 8 rounded): gelnet passes eta0 (3 pi / 8) / 1.178225;
- one surface cutoff per pair for every term: the terms are isolated, so each has its own.

The random term is compared statistically (per-pair variance over many steps against 2 kT Gamma_R / dt).
The stock path (rescaled DPD + Morse + contact table) is checked on the same build.
"""

import math

import numpy as np
import pytest

import gelnet
import gelnet.sim as gs
from gelnet.sim import stages
from gelnet.sim.engines import embedded as E
from gelnet.sim.engines import hoomd as H
from gelnet.sim.protocol import pair_table
from gelnet.sim import _reference as R

hoomd = pytest.importorskip("hoomd", reason=f"HOOMD-blue is not installed ({H.INSTALL_HINT})")
if not H.detect_features(hoomd).authors_dpdmorse:  # pragma: no cover - stock HOOMD
    pytest.skip("HOOMD-blue without the authors' DPDMorse (stock build)", allow_module_level=True)

L = 20.0
A = {0: 1.0, 1: 2.0, 2: 0.0}  # S, L, W radii (engine type order)
GAPS = (-0.02, -0.004, -1e-4, 2e-4, 7e-4, 0.003, 0.02, 0.07, 0.2, 0.5, 0.95)
TOL = 1e-10


def _scene(**ia):
    # explicit scenes need dpd = true: a term other than DPD is isolated with A = gamma = 0
    base = {"morse": False, "contact": False, "lubrication": False, "dpd": True, "dpd_A_kT": 0.0, "dpd_gamma": 0.0}
    base.update(ia)
    return gs.Scene.from_dict({"name": "oracle", "fidelity": "explicit",
                               "system": {"L": L, "solvent": True, "phi": 0.05},
                               "interactions": base, "protocol": {"equilibrate": 0.01, "gelate": 0.01}})


def _config(rng, n_beads=1500):
    """Positions inside HOOMD's box (fractional in [-1/2, 1/2)), type ids, velocities and the box."""
    box = gelnet.Box(L, L, L, xy=float(rng.uniform(-0.5, 0.5)))
    M = box.matrix
    pos, typ = [], []
    kinds = [(0, 0), (0, 1), (1, 1)]
    for ti, tj in kinds:
        for h in GAPS:
            for _ in range(1000):  # a pair clear of every other colloid (gaps > 0.05: no unintended overlap)
                c = M @ rng.uniform(-0.5, 0.5, 3)
                e = rng.normal(size=3)
                e /= np.linalg.norm(e)
                d = A[ti] + A[tj] + h
                p1, p2 = c + 0.5 * d * e, c - 0.5 * d * e
                ok = True
                if pos:
                    P, aq = np.array(pos), np.array([A[t] for t in typ])
                    for p, tp in ((p1, ti), (p2, tj)):
                        dq = R.min_image(p - P, np.array([L, L, L, box.xy]))[0]
                        ok = ok and bool(np.all(np.linalg.norm(dq, axis=1) - A[tp] - aq >= 0.05))
                if ok:
                    pos += [p1, p2]
                    typ += [ti, tj]
                    break
            else:  # pragma: no cover
                raise RuntimeError(f"placement failed after {len(pos)} colloids")
    pos += [M @ s for s in rng.uniform(-0.5, 0.5, (n_beads, 3))]
    typ += [2] * n_beads
    pos = np.array(pos)
    # into HOOMD's box: fractional coordinates in [-1/2, 1/2)
    s = np.linalg.solve(M, pos.T).T
    s -= np.floor(s + 0.5)
    pos = (M @ s.T).T
    vel = rng.normal(scale=0.5, size=pos.shape)
    return pos, np.array(typ), vel, box


def _overlapping_colloid_pairs(pos, typ, box):
    i, j, d = R.all_pairs(pos, np.array([box.Lx, box.Ly, box.Lz, box.xy]))
    a = np.array([A[t] for t in typ])
    h = np.linalg.norm(d, axis=1) - a[i] - a[j]
    sel = (h <= 0) & (typ[i] < 2) & (typ[j] < 2)
    return i[sel], j[sel]


def _colloid_pair_active(scene, stage):
    """Colloid pairs have a HOOMD cutoff (some colloid term on); else HOOMD never evaluates them."""
    ia = scene.interactions
    return bool((ia.morse and stage.D0 > 0) or ia.contact or ia.lubrication or (ia.dpd and ia.dpd_gamma > 0))


def authors_expected(scene, stage, pos, typ, box, vel):
    """gelnet's forces and virial mapped to the authors' conventions (measured, docs/sim.md).

    Overlapping colloid pairs (h <= 0): with the contact force on, that force alone; with it off, Morse alone,
    with D0 = U0_ij or, where U0_ij = 0, D0 = 10 sys_kT (their "built-in repulsion"; sys_kT = kT here) -- where
    the pair is evaluated at all (some colloid term on). No drag or lubrication there. Their virial holds no
    contact force.
    """
    F, W = E.pair_forces_on(scene, stage, pos, typ, box, vel=vel)
    F, W = F.copy(), W.copy()
    ia = scene.interactions
    no_contact = scene.replace(**{"interactions.contact": False})
    b = np.array([box.Lx, box.Ly, box.Lz, box.xy])
    for i, j in zip(*_overlapping_colloid_pairs(pos, typ, box)):
        Fp, Wp = E.pair_forces_on(no_contact, stage, pos[[i, j]], typ[[i, j]], box, vel=vel[[i, j]])
        F[i] -= Fp[0]
        F[j] -= Fp[1]
        W -= Wp
        if not ia.contact and _colloid_pair_active(scene, stage):
            d = R.min_image((pos[i] - pos[j])[None, :].copy(), b)[0][0]
            r = float(np.linalg.norm(d))
            h = r - A[int(typ[i])] - A[int(typ[j])]
            U0 = stage.D0 * (A[int(typ[i])] + A[int(typ[j])]) / 2 if (ia.morse and stage.D0 > 0) else 10 * ia.kT
            x = math.exp(-stage.kappa * h)
            fv = 2 * stage.kappa * U0 * (x * x - x) * d / r
            F[i] += fv
            F[j] -= fv
            W += np.array([d[0] * fv[0], d[0] * fv[1], d[0] * fv[2], d[1] * fv[1], d[1] * fv[2], d[2] * fv[2]])
    if scene.interactions.contact:
        only = scene.replace(**{"interactions.morse": False, "interactions.lubrication": False,
                                "interactions.dpd_A_kT": 0.0, "interactions.dpd_gamma": 0.0})
        W -= E.pair_forces_on(only, stage, pos, typ, box, vel=vel)[1]
    return F, W


def _close(got, want, what):
    scale = max(float(np.max(np.abs(want))), 1e-300)
    err = float(np.max(np.abs(got - want)))
    assert err <= TOL * scale, f"{what}: max error {err:.3e} > {TOL:g} x {scale:.3e}"
    return err / scale


TERMS = {
    "dpd-conservative": dict(dpd_A_kT=25.0),
    "morse": dict(morse=True),
    "contact": dict(contact=True),
    "dissipative": dict(dpd_gamma=4.5),
    "lubrication": dict(lubrication=True),
    "all (one cutoff)": dict(dpd_A_kT=25.0, dpd_gamma=4.5, morse=True, contact=True, lubrication=True,
                             morse_cutoff=60.0),
}


@pytest.mark.parametrize("term", list(TERMS))
def test_dpdmorse_equals_embedded_per_term(term, seed):
    rng = np.random.default_rng(seed)
    pos, typ, vel, box = _config(rng)
    sc = _scene(**TERMS[term])
    st = stages(sc)[1]
    Fh, Wh = H.pair_forces_on(sc, st, pos, typ, box, vel=vel, backend="authors")
    Fg, Wg = authors_expected(sc, st, pos, typ, box, vel)
    assert np.max(np.abs(Fg)) > 0
    _close(Fh, Fg, f"{term} forces")
    if term == "contact":
        assert np.all(Wh == 0.0)  # their virial holds no contact force
    else:
        _close(Wh, Wg, f"{term} virial")


def test_mapping_is_needed_and_right(seed):
    """Without the mapping the engines differ where the conventions differ (so the mapping is not vacuous)."""
    rng = np.random.default_rng(seed)
    pos, typ, vel, box = _config(rng, n_beads=0)
    sc = _scene(morse=True, contact=True, lubrication=True, morse_cutoff=60.0)
    st = stages(sc)[1]
    Fh, Wh = H.pair_forces_on(sc, st, pos, typ, box, vel=vel, backend="authors")
    Fg, Wg = E.pair_forces_on(sc, st, pos, typ, box, vel=vel)
    i, j = _overlapping_colloid_pairs(pos, typ, box)
    assert len(i) == 9  # three overlapping gaps per kind
    assert np.max(np.abs(Fh[i] - Fg[i])) > 1.0  # Morse + lubrication of the overlapping pairs
    Fm, _ = authors_expected(sc, st, pos, typ, box, vel)
    _close(Fh, Fm, "mapped")
    # the squeeze coefficient: without the eta map HOOMD's mu is 1.178225 / (3 pi / 8) = 1 + 1.09e-4 higher
    assert H.ETA_MAP == pytest.approx(3 * math.pi / 8 / 1.178225, rel=1e-15)


def test_scaled_D0_has_no_effect_in_dpdmorse():
    """Measured: their ``scaled_D0=True`` leaves DPDMorse's D0 unscaled, so gelnet passes U0_ij = D0 (a_i + a_j)/2."""
    sc = _scene(morse=True)
    st = stages(sc)[1]
    box = gelnet.Box(L, L, L)
    for ti, tj in ((0, 0), (0, 1), (1, 1)):
        pos = np.array([[0.0, 0.0, 0.0], [A[ti] + A[tj] + 0.01, 0.0, 0.0]])
        typ = np.array([ti, tj])
        Fg, _ = E.pair_forces_on(sc, st, pos, typ, box)
        U0 = st.D0 * (A[ti] + A[tj]) / 2
        for scaled in (False, True):
            _close(_direct_dpdmorse(pos, typ, D0=U0, scaled=scaled), Fg, f"U0 passed, scaled_D0={scaled}, {ti}{tj}")
            _close(_direct_dpdmorse(pos, typ, D0=st.D0, scaled=scaled), Fg * st.D0 / U0, f"D0 passed, {ti}{tj}")


def _direct_dpdmorse(pos, typ, *, D0, scaled, kappa=60.0):
    sim = hoomd.Simulation(device=hoomd.device.CPU(), seed=1)
    snap = hoomd.Snapshot()
    snap.configuration.box = [L, L, L, 0, 0, 0]
    snap.particles.N = len(pos)
    snap.particles.types = ["W", "S", "L"]
    snap.particles.typeid[:] = [int(t) + 1 for t in typ]
    snap.particles.position[:] = pos
    snap.particles.diameter[:] = [2 * A[int(t)] for t in typ]
    sim.create_state_from_snapshot(snap)
    nl = hoomd.md.nlist.Cell(buffer=0.4, exclusions=())
    f = hoomd.md.pair.DPDMorse(nlist=nl, kT=0.0, default_r_cut=0.0, scaled_D0=scaled)
    for a in ("W", "S", "L"):
        for b in ("W", "S", "L"):
            f.params[(a, b)] = dict(A0=0.0, gamma=0.0, D0=D0, alpha=kappa, r0=0.0, eta=0.0, f_contact=0.0, a1=0.0,
                                    a2=0.0, rcut=0.1, scaled_D0=scaled)
            f.r_cut[(a, b)] = 0.0 if "W" in (a, b) else 4.2
    sim.operations.integrator = hoomd.md.Integrator(dt=1e-3, forces=[f],
                                                    methods=[hoomd.md.methods.ConstantVolume(hoomd.filter.All())])
    sim.run(0)
    return np.asarray(f.forces, dtype=np.float64)


# ---------------------------------------------------------------------- random term
LR = 30.0  # the random-term box: pairs 7.5 apart, only the partners interact


def _isolated_pairs(kinds):
    """Pairs (types, gap) along x, on a 4 x 2 grid in y, z 7.5 apart."""
    pos, typ = [], []
    for k, (ti, tj, h) in enumerate(kinds):
        c = np.array([-5.0, -11.25 + 7.5 * (k % 4), -7.5 + 15.0 * (k // 4)])
        d = A[ti] + A[tj] + h
        pos += [c, c + np.array([d, 0.0, 0.0])]
        typ += [ti, tj]
    pos, typ = np.array(pos), np.array(typ)
    i, j, dd = R.all_pairs(pos, np.array([LR, LR, LR, 0.0]))
    a = np.array([A[t] for t in typ])
    gap = np.linalg.norm(dd, axis=1) - a[i] - a[j]
    assert np.all(gap[(j - i != 1) | (i % 2 == 1)] > 1.5)
    return pos, typ


RANDOM_PAIRS = [(2, 2, 0.3), (2, 2, 0.8), (0, 2, 0.1), (1, 2, 0.04), (0, 0, 0.05), (0, 1, 0.3), (1, 1, 0.6)]


def _hoomd_random_samples(sc, st, pos, typ, n_steps):
    """Pair forces along x of each pair's first particle, one per step, from DPDMorse at kT with no motion."""
    plan = H.hoomd_plan(sc, features=H.detect_features(hoomd), backend="authors")
    stp = next(s for s in plan.stages if s.name == st.name)
    names = [H.ENGINE_TYPES[int(t)] for t in typ]
    sim = hoomd.Simulation(device=hoomd.device.CPU(), seed=7)
    snap = H._snapshot(hoomd, plan, pos, np.zeros_like(pos), names, np.array([LR, LR, LR, 0.0]))
    snap.particles.mass[:] = 1e300  # nothing moves: velocities stay 0, the force is the random term alone
    sim.create_state_from_snapshot(snap)
    forces = H._stage_forces(hoomd, plan, stp, H._nlist(hoomd, plan), st.kT)
    sim.operations.integrator = hoomd.md.Integrator(dt=plan.dt, forces=forces,
                                                    methods=[hoomd.md.methods.ConstantVolume(hoomd.filter.All())])
    out = np.empty((n_steps, len(pos) // 2))
    vir = np.empty(n_steps)
    sim.always_compute_pressure = True
    for k in range(n_steps):
        sim.run(1)
        F = np.asarray(forces[0].forces)
        out[k] = F[0::2, 0]
        vir[k] = np.asarray(forces[0].virials)[:, 0].sum()
    return out, vir


def _gamma_R(sc, ti, tj, h, convention):
    """Random-force variance coefficient: Var(F) = 2 kT Gamma_R / dt."""
    ia = sc.interactions
    colloid = A[ti] > 0 and A[tj] > 0
    if colloid:
        w = 1 - h / ia.dpd_rc
        mu = 3 * math.pi / 8 * ia.eta0 * (A[ti] + A[tj]) ** 2 / max(h, ia.lubrication_hmin)
        return (ia.dpd_gamma + mu) * w * w if convention == "authors" else ia.dpd_gamma * w * w + mu
    ac = max(A[ti], A[tj])
    rsc = (ia.dpd_rc**3 + ac**3) ** (1 / 3)
    w = 1 - h / (rsc - ac)
    return ia.dpd_gamma * w * w


def test_random_term_variance_both_engines():
    n = 3000
    sc = _scene(dpd_gamma=4.5, lubrication=True)
    st = stages(sc)[1]
    pos, typ = _isolated_pairs(RANDOM_PAIRS)
    samples, vir = _hoomd_random_samples(sc, st, pos, typ, n)
    # the embedded engine: the same pairs, its own noise stream over n steps
    tab, prm = pair_table(sc, st)
    radii = np.array([A[int(t)] for t in typ])
    b = np.array([LR, LR, LR, 0.0])
    pi, pj = R.build_pairs(pos, typ, radii, b, tab, 0.0)
    g = np.empty((n, len(RANDOM_PAIRS)))
    force, w6 = np.zeros_like(pos), np.zeros(6)
    for k in range(n):
        R.pair_forces(pos, np.zeros_like(pos), typ, radii, pi, pj, b, tab, prm, 3, k, force, w6)
        g[k] = force[0::2, 0]
    sd = math.sqrt(0.8 / n)  # standard error of the variance of uniform noise, relative
    se = 4 * sd
    for k, (ti, tj, h) in enumerate(RANDOM_PAIRS):
        for conv, data in (("authors", samples[:, k]), ("gelnet", g[:, k])):
            want = 2 * st.kT * _gamma_R(sc, ti, tj, h, conv) / sc.protocol.dt
            got = float(np.mean(data**2))
            assert abs(got / want - 1) < se, (conv, ti, tj, h, got, want)
            assert abs(float(np.mean(data))) < 4 * math.sqrt(want / n)
    # the lubricated pairs tell the conventions apart (FDT broken by theirs: (gamma + mu) w^2 < gamma w^2 + mu)
    k = RANDOM_PAIRS.index((0, 0, 0.05))
    ratio = _gamma_R(sc, 0, 0, 0.05, "authors") / _gamma_R(sc, 0, 0, 0.05, "gelnet")
    assert ratio < 1 - 4 * sd and abs(np.mean(samples[:, k] ** 2) / np.mean(g[:, k] ** 2) - ratio) < 6 * sd
    # and their virial holds no random force
    assert np.max(np.abs(vir)) < 1e-200  # (the drag of velocities ~1e-300 only)


# ---------------------------------------------------------------------- stock path on the authors' build
STOCK_TERMS = {
    "dpd-conservative": dict(dpd_A_kT=25.0, dpd_gamma=4.5),  # at rest: the drag vanishes
    "dissipative": dict(dpd_gamma=4.5),
    "morse": dict(morse=True),
}


@pytest.mark.parametrize("term", list(STOCK_TERMS))
def test_stock_path_equals_embedded(term, seed):
    """Rescaled md.pair.DPD and md.pair.Morse (f_contact = 0) on this build: gelnet's law at every gap."""
    rng = np.random.default_rng(seed)
    pos, typ, vel, box = _config(rng)
    sc = _scene(**STOCK_TERMS[term])
    st = stages(sc)[1]
    if term == "dpd-conservative":
        vel = np.zeros_like(vel)
    Fh, Wh = H.pair_forces_on(sc, st, pos, typ, box, vel=vel, backend="stock")
    Fg, Wg = E.pair_forces_on(sc, st, pos, typ, box, vel=vel)
    _close(Fh, Fg, f"stock {term} forces")
    _close(Wh, Wg, f"stock {term} virial")  # measured: md.pair.DPD's virial holds its drag on this build


def test_stock_contact_table(seed):
    """The contact table: exact on the overlap branch, within its interpolation bound inside the range."""
    rng = np.random.default_rng(seed)
    pos, typ, vel, box = _config(rng, n_beads=0)
    sc = _scene(contact=True)
    st = stages(sc)[1]
    Fh, Wh = H.pair_forces_on(sc, st, pos, typ, box, backend="stock")
    Fg, Wg = E.pair_forces_on(sc, st, pos, typ, box)
    i, j, d = R.all_pairs(pos, np.array([box.Lx, box.Ly, box.Lz, box.xy]))
    a = np.array([A[t] for t in typ])
    h = np.linalg.norm(d, axis=1) - a[i] - a[j]
    fc = sc.interactions.contact_fc_kT * sc.interactions.kT
    for p, q, hh in zip(i, j, h):
        if hh >= sc.interactions.contact_range:
            continue
        s3 = ((a[p] + a[q]) / 2) ** 3
        err = np.max(np.abs(Fh[[p, q]] - Fg[[p, q]]))
        bound = 1e-10 * fc * s3 if hh <= 0 else 7.6e-5 * fc * s3
        assert err <= bound, (hh, err, bound)


# ---------------------------------------------------------------------- runs on the real build
def _small_run_scene(**kw):
    d = {"name": "hoomd-run", "engine": "hoomd", "system": {"L": 16.0},
         "protocol": {"seed": 4, "equilibrate": 0.1, "gelate": 0.4},
         "output": {"frame_period": 100, "log_period": 50, "checkpoint_period": 200}}
    d.update(kw)
    return gs.Scene.from_dict(d)


def test_real_run_writes_embedded_schema_and_resumes(tmp_path, monkeypatch):
    """A HOOMD run killed mid-stage resumes from restart.gsd; frames and logs land on the embedded engine's steps
    with its schema (types, diameters, log keys), and gelnet.io reads them."""
    import gsd.hoomd

    sc = _small_run_scene()
    full = gs.run(sc, engine="hoomd", out=tmp_path / "full")
    emb = gs.run(sc, engine="embedded", out=tmp_path / "emb")
    with gsd.hoomd.open(str(full.trajectory)) as a, gsd.hoomd.open(str(emb.trajectory)) as b:
        assert [int(f.configuration.step) for f in a] == [int(f.configuration.step) for f in b]
        assert list(a[0].particles.types) == list(b[0].particles.types)
        np.testing.assert_array_equal(a[0].particles.diameter, b[0].particles.diameter)
        np.testing.assert_array_equal(a[0].particles.typeid, b[0].particles.typeid)
        np.testing.assert_allclose(a[0].particles.position, b[0].particles.position, atol=1e-5)  # same start
    with gsd.hoomd.open(str(full.log)) as a, gsd.hoomd.open(str(emb.log)) as b:
        assert [int(f.configuration.step) for f in a] == [int(f.configuration.step) for f in b]
        assert set(a[-1].log) == set(b[-1].log)
    fr = gelnet.io.read_frame(full.trajectory)
    assert fr.positions.shape[0] == sc.system.n_colloids and np.all(np.isfinite(fr.positions))

    calls = {"n": 0}
    real = H._advance

    def killing(sim, n):
        calls["n"] += 1
        if calls["n"] == 5:  # after the checkpoint at step 200, mid-gelation
            raise KeyboardInterrupt
        real(sim, n)

    monkeypatch.setattr(H, "_advance", killing)
    with pytest.raises(KeyboardInterrupt):
        gs.run(sc, engine="hoomd", out=tmp_path / "cut")
    monkeypatch.setattr(H, "_advance", real)
    with gsd.hoomd.open(str(tmp_path / "cut" / "restart.gsd")) as f:
        assert int(f[0].configuration.step) == 200
    res = gs.run(sc, engine="hoomd", out=tmp_path / "cut", resume=True)
    assert res.resumed and res.n_steps == full.n_steps
    with gsd.hoomd.open(str(res.trajectory)) as a, gsd.hoomd.open(str(full.trajectory)) as b:
        assert [int(f.configuration.step) for f in a] == [int(f.configuration.step) for f in b]
        # the resumed state restarts from HOOMD's float32 restart file: close, not bitwise
        np.testing.assert_allclose(a[-1].particles.position, b[-1].particles.position, atol=0.05)


def test_contact_only_terms_equal_the_contact_scene(seed):
    """``pair_forces_on(..., terms="contact")`` is the scene with every other term off (what the HOOMD writer adds
    to the authors' virial, which holds no contact force)."""
    rng = np.random.default_rng(seed)
    pos, typ, vel, box = _config(rng, n_beads=0)
    sc = _scene(morse=True, contact=True, lubrication=True, morse_cutoff=60.0)  # one cutoff, as theirs
    st = stages(sc)[1]
    F, W = E.pair_forces_on(sc, st, pos, typ, box, vel=vel, terms="contact")
    Fo, Wo = E.pair_forces_on(_scene(contact=True), st, pos, typ, box, vel=vel)
    assert np.max(np.abs(Wo)) > 0
    np.testing.assert_array_equal(F, Fo)
    np.testing.assert_array_equal(W, Wo)
    Fh, Wh = H.pair_forces_on(sc, st, pos, typ, box, vel=vel, backend="authors")
    _close(Wh + W, authors_expected(sc, st, pos, typ, box, vel)[1] + W, "HOOMD virial + contact")
    with pytest.raises(gelnet.errors.InvalidInputError, match="'all' or 'contact'"):
        E.pair_forces_on(sc, st, pos, typ, box, terms="morse")


def test_real_run_stress_holds_the_contact_force(tmp_path):
    """The stress a HOOMD run logs is the whole pair virial: recomputed from each frame by the embedded engine (all
    terms, plus gelnet's kinetic part) it matches, where the contact force is active too (the authors' virial
    leaves it out; the writer adds it back). Frames are float32: a stiff contact pair then moves the recomputed
    contact stress by up to ~1 % of itself."""
    import gsd.hoomd
    from gelnet.sim.protocol import build_system

    sc = _small_run_scene(protocol={"seed": 4, "equilibrate": 0.1, "gelate": 3.0},
                          output={"frame_period": 500, "log_period": 100, "checkpoint_period": 100000})
    res = gs.run(sc, engine="hoomd", out=tmp_path / "r")
    m = build_system(sc)["mass"]
    active = 0
    with gsd.hoomd.open(str(res.trajectory)) as f, gsd.hoomd.open(str(res.log)) as g:
        logged = {int(x.configuration.step): np.asarray(x.log["md/compute/ThermodynamicQuantities/pressure_tensor"],
                                                        dtype=np.float64) for x in g}
        for fr in f:
            pos = fr.particles.position.astype(np.float64)
            vel = fr.particles.velocity.astype(np.float64)
            typ = fr.particles.typeid.astype(np.int64)
            b = fr.configuration.box
            box = gelnet.Box(*map(float, b[:3]), xy=float(b[3]))
            stage = stages(sc)[int(fr.log["gelnet/stage"][0])]
            V = box.Lx * box.Ly * box.Lz
            k = np.einsum("i,ia,ib->ab", m, vel, vel)
            kin = np.array([k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2], k[2, 2]])
            want = (kin + E.pair_forces_on(sc, stage, pos, typ, box)[1]) / V
            contact = E.pair_forces_on(sc, stage, pos, typ, box, terms="contact")[1] / V
            got = logged[int(fr.configuration.step)]
            tol = 1e-4 * np.max(np.abs(want)) + 0.02 * np.max(np.abs(contact))
            assert np.max(np.abs(got - want)) <= tol, (fr.configuration.step, got, want, contact)
            if np.max(np.abs(contact)) > 0.1 * np.max(np.abs(want)):
                active += 1
                # without the writer's correction the logged stress would miss it by far more than the tolerance
                assert np.max(np.abs(got - contact - want)) > 10 * tol
    assert active >= 1  # this seed's gel has stiff-contact pairs at some frames (measured: 3 of 8)
