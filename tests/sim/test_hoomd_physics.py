"""Same physics, both engines: small scenes run on the embedded engine and on the authors' HOOMD-blue build.

Statistical comparisons, within the seed-to-seed spread: DPD temperature of the explicit solvent, colloid
diffusion in it, gelation statistics (mean coordination z(t), final tetrahedral fraction) of the implicit gel,
and the solvent's shear viscosity (where the authors' BoxShear differs, the difference is asserted as measured).
The default run keeps one short scene per quantity; ``-m slow`` runs several seeds. Numbers in docs/sim.md.
"""

import numpy as np
import pytest

import gelnet
import gelnet.sim as gs
from gelnet.sim.engines import hoomd as H
from gelnet.topology import contact_network, tetrahedra

hoomd = pytest.importorskip("hoomd", reason=f"HOOMD-blue is not installed ({H.INSTALL_HINT})")
if not H.detect_features(hoomd).authors_dpdmorse:  # pragma: no cover - stock HOOMD
    pytest.skip("HOOMD-blue without the authors' DPDMorse (stock build)", allow_module_level=True)

ENGINES = ("embedded", "hoomd")


def _log(path, key):
    import gsd.hoomd

    with gsd.hoomd.open(str(path)) as f:
        steps = np.array([int(fr.configuration.step) for fr in f])
        vals = np.array([np.asarray(fr.log[key], dtype=np.float64) for fr in f])
    return steps, vals


def explicit_fluid(seed, *, L=10.0, time=0.6, **extra):
    d = {"name": "same-physics-fluid", "fidelity": "explicit",
         "system": {"L": L, "phi": 0.02, "large_fraction": 0.0, "solvent": True},
         "interactions": {"dpd": True, "morse": False},
         "protocol": {"seed": seed, "equilibrate": 0.1, "gelate": time},
         "output": {"frame_period": 50, "log_period": 20, "checkpoint_period": 100000}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return gs.Scene.from_dict(d)


def implicit_gel(seed, *, L=20.0, gelate=4.0):
    return gs.Scene.from_dict({"name": "same-physics-gel", "system": {"L": L},
                               "protocol": {"seed": seed, "equilibrate": 0.2, "gelate": gelate},
                               "output": {"frame_period": 500, "log_period": 100, "checkpoint_period": 100000}})


def dpd_temperature(engine, seed, tmp_path, **kw):
    res = gs.run(explicit_fluid(seed, **kw), engine=engine, out=tmp_path / f"T-{engine}-{seed}")
    steps, T = _log(res.log, "md/compute/ThermodynamicQuantities/kinetic_temperature")
    return float(np.mean(T[len(T) // 2:, 0]))


def coordination_curve(engine, seed, tmp_path, **kw):
    sc = implicit_gel(seed, **kw)
    res = gs.run(sc, engine=engine, out=tmp_path / f"z-{engine}-{seed}")
    tr = gelnet.io.open(res.trajectory)
    z, tet = [], 0.0
    for fr in tr:
        net = contact_network(fr, delta=3.0 / sc.interactions.kappa)
        z.append(2 * net.n_bonds / fr.positions.shape[0])
    net = contact_network(tr[-1], delta=3.0 / sc.interactions.kappa)
    tet = float(np.mean(tetrahedra(net).bond_mask)) if net.n_bonds else 0.0
    return np.array(z), tet


def test_dpd_temperature_fast(tmp_path):
    """One short explicit scene per engine from the same start: the same DPD temperature history.

    The lattice start heats the fluid to ~0.115 and the DPD thermostat brings it back over a few time units
    (both engines: docs/sim.md), so the engines are compared with each other at equal times (3 %) and with kT
    loosely (15 %)."""
    T = {e: dpd_temperature(e, 1, tmp_path, time=0.5) for e in ENGINES}
    assert abs(T["hoomd"] / T["embedded"] - 1) < 0.03, T
    for e in ENGINES:
        assert abs(T[e] / 0.1 - 1) < 0.15, T


def test_gelation_fast(tmp_path):
    """One short implicit gel per engine: bonds form at the same pace (z within 25 % after 4 time units)."""
    z = {e: coordination_curve(e, 2, tmp_path, gelate=2.0)[0] for e in ENGINES}
    assert z["embedded"][0] == z["hoomd"][0]  # the same start
    assert abs(z["hoomd"][-1] / z["embedded"][-1] - 1) < 0.25, z


@pytest.mark.slow
def test_dpd_temperature_seeds(tmp_path):
    T = {e: [dpd_temperature(e, s, tmp_path, time=2.0) for s in (1, 2, 3)] for e in ENGINES}
    print("DPD temperature", T)
    for e in ENGINES:
        assert abs(np.mean(T[e]) / 0.1 - 1) < 0.08, T
    spread = max(np.std(T["embedded"]), np.std(T["hoomd"]), 1e-3)
    assert abs(np.mean(T["embedded"]) - np.mean(T["hoomd"])) < 4 * spread, T


@pytest.mark.slow
def test_gelation_statistics_seeds(tmp_path):
    out = {e: [coordination_curve(e, s, tmp_path) for s in (1, 2, 3)] for e in ENGINES}
    z = {e: np.array([c[0] for c in out[e]]) for e in ENGINES}
    tet = {e: np.array([c[1] for c in out[e]]) for e in ENGINES}
    print("z(t)", {e: z[e].mean(axis=0).round(3).tolist() for e in ENGINES},
          {e: z[e].std(axis=0).round(3).tolist() for e in ENGINES}, "tetrahedral fraction", tet)
    for k in range(1, z["embedded"].shape[1]):
        spread = max(z["embedded"][:, k].std(), z["hoomd"][:, k].std(), 0.02)
        assert abs(z["embedded"][:, k].mean() - z["hoomd"][:, k].mean()) < 4 * spread, (k, z)
    spread = max(tet["embedded"].std(), tet["hoomd"].std(), 0.02)
    assert abs(tet["embedded"].mean() - tet["hoomd"].mean()) < 4 * spread, tet


def sheared_fluid(engine, seed, tmp_path, rate=1.0, deformer="lees-edwards"):
    sc = explicit_fluid(seed, time=0.3, protocol={"shear": {"strain": 2.0, "rate": rate, "deformer": deformer}},
                        output={"shear_log_period": 10, "shear_frame_period": 200})
    out = tmp_path / f"eta-{engine}-{seed}-{deformer}"
    if engine == "hoomd" and deformer == "lees-edwards":
        with pytest.warns(Warning, match="not Lees-Edwards"):
            res = gs.run(sc, engine=engine, out=out)
    else:
        res = gs.run(sc, engine=engine, out=out)
    steps, s = _log(res.log, "gelnet/shear_stress")
    start = 400 + int(1.0 / sc.protocol.dt)  # equilibrate + gelate, then one strain unit to steady state
    sel = steps > start
    import gsd.hoomd

    with gsd.hoomd.open(str(res.trajectory)) as f:
        fr = f[-1]
        y, vx = fr.particles.position[:, 1], fr.particles.velocity[:, 0]
        w = fr.particles.typeid == 2
        edge = np.abs(y[w]) > 0.4 * sc.system.L
        lag = float(np.mean(np.abs(vx[w][edge])) / np.mean(np.abs(rate * y[w][edge])))
    return float(np.mean(s[sel, 0]) / rate), lag


@pytest.mark.slow
def test_sheared_fluid_viscosity(tmp_path):
    """The solvent viscosity from a sheared DPD fluid (L = 10, rate 1, strain 2).

    Embedded (Lees-Edwards): eta near the Groot-Warren estimate 0.32. HOOMD with the authors' BoxShear (measured,
    docs/sim.md): no velocity remap at the y faces and no image streaming velocity in the pair drag, so the
    layers at the faces are dragged together (edge beads at ~52 % of the affine speed) and the measured
    stress is not the viscous one; asserted as that measured difference, not as agreement."""
    eta = {e: [sheared_fluid(e, s, tmp_path) for s in (1, 2)] for e in ENGINES}
    print("eta, edge speed / affine", eta)
    emb = np.array(eta["embedded"])
    hd = np.array(eta["hoomd"])
    assert abs(emb[:, 0].mean() / 0.32 - 1) < 0.25
    assert abs(emb[:, 1].mean() - 1) < 0.1  # the affine profile holds to the faces
    assert hd[:, 1].mean() < 0.85 and hd[:, 0].mean() < 0.5 * emb[:, 0].mean()


def test_boxshear_same_on_both_engines(tmp_path):
    """The authors' shear (deformer "boxshear": a tilting box, no Lees-Edwards remap) run on their build and
    emulated by the embedded engine: the same flow. Measured (seeds 1, 2; docs/sim.md): edge layers at 0.530 /
    0.520 (embedded) and 0.524 / 0.517 (HOOMD) of the affine speed, sigma_xy / rate 0.004 / -0.059 and -0.050 /
    0.013 (about zero: not the viscosity 0.31 that Lees-Edwards gives on the same fluid)."""
    got = {e: sheared_fluid(e, 1, tmp_path, deformer="boxshear") for e in ENGINES}
    print("boxshear: sigma/rate, edge speed / affine", got)
    (eta_e, lag_e), (eta_h, lag_h) = got["embedded"], got["hoomd"]
    assert abs(lag_e - lag_h) < 0.05 and lag_e < 0.6 and lag_h < 0.6, got
    assert abs(eta_e) < 0.12 and abs(eta_h) < 0.12, got


def colloid_msd(engine, seed, tmp_path, time=2.0):
    """Mean-square displacement of the small colloids in the explicit solvent (no Morse), from the gelation
    stage's start, at each frame: (times, msd)."""
    import gsd.hoomd

    sc = explicit_fluid(seed, time=time, system={"phi": 0.1}, output={"frame_period": 200})
    res = gs.run(sc, engine=engine, out=tmp_path / f"D-{engine}-{seed}")
    with gsd.hoomd.open(str(res.trajectory)) as f:
        frames = [fr for fr in f if int(fr.configuration.step) >= 100]  # from the end of equilibration
        col = frames[0].particles.typeid == 0
        L = sc.system.L

        def unwrapped(fr):
            return fr.particles.position[col].astype(np.float64) + L * fr.particles.image[col]

        x0 = unwrapped(frames[0])
        t = np.array([(int(fr.configuration.step) - int(frames[0].configuration.step)) * sc.protocol.dt
                      for fr in frames])
        msd = np.array([np.mean(np.sum((unwrapped(fr) - x0) ** 2, axis=1)) for fr in frames])
    return t, msd


@pytest.mark.slow
def test_colloid_diffusion_seeds(tmp_path):
    """Small colloids (phi = 0.1, ~24 per box) in the DPD solvent: the same MSD(t) on both engines."""
    out = {e: [colloid_msd(e, s, tmp_path) for s in (1, 2, 3)] for e in ENGINES}
    m = {e: np.array([o[1] for o in out[e]]) for e in ENGINES}
    t = out["embedded"][0][0]
    print("t", t.round(2).tolist(), "MSD", {e: m[e].mean(axis=0).round(4).tolist() for e in ENGINES},
          {e: m[e].std(axis=0).round(4).tolist() for e in ENGINES})
    for k in range(1, len(t)):
        spread = max(m["embedded"][:, k].std(), m["hoomd"][:, k].std(), 1e-3)
        assert abs(m["embedded"][:, k].mean() - m["hoomd"][:, k].mean()) < 4 * spread, (k, m)


@pytest.mark.slow
def test_percolation_time_and_tetrahedra_same_within_seed_spread(tmp_path):
    """Gelation to percolation on both engines (L = 20 implicit gel, t = 200, eight seeds each): the time to
    percolation (gelnet.topology.percolation_time, frames every 2 time units), the final tetrahedral fraction, the
    final mean coordination and the colloids' kinetic temperature over the second half agree within the
    seed-to-seed spread. Three seeds (session 5) left z 0.15 apart (HOOMD higher, 3 standard errors); eight seeds
    (session 7) put the two means 0.02 apart: the gap was the seeds' (docs/sim.md)."""
    from gelnet.topology import percolation_time

    seeds = range(1, 9)
    got = {q: {e: [] for e in ENGINES} for q in ("t_perc", "tet", "z", "T")}
    for e in ENGINES:
        for seed in seeds:
            sc = gs.Scene.from_dict({"name": "same-physics-perc", "system": {"L": 20.0},
                                     "protocol": {"seed": seed, "equilibrate": 0.2, "gelate": 200.0},
                                     "output": {"frame_period": 2000, "log_period": 1000,
                                                "checkpoint_period": 1000000}})
            res = gs.run(sc, engine=e, out=tmp_path / f"p-{e}-{seed}")
            p = percolation_time(res.trajectory, origin=sc.protocol.equilibrate)
            assert p.found, (e, seed)
            got["t_perc"][e].append(p.time)
            with gelnet.io.open(res.trajectory) as tr:
                net = contact_network(tr[-1], delta=3.0 / sc.interactions.kappa)
            got["tet"][e].append(float(np.mean(tetrahedra(net).bond_mask)))
            got["z"][e].append(2 * net.n_bonds / net.n_particles)
            _, T = _log(res.log, "md/compute/ThermodynamicQuantities/kinetic_temperature")
            got["T"][e].append(float(np.mean(T[len(T) // 2:, 0])))
    print({q: {e: np.round(v, 4).tolist() for e, v in d.items()} for q, d in got.items()})
    for q, floor in (("t_perc", 2.0), ("tet", 0.02), ("z", 0.02)):
        a, b = np.array(got[q]["embedded"]), np.array(got[q]["hoomd"])
        se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        assert abs(a.mean() - b.mean()) <= 3 * se + floor, (q, got[q])
    # the aging gel is warmer than the bath on both engines, by the heat of the bonds still forming (T - kT tracks
    # m/(3 zeta) |dU/dt|; 0.1015 without Morse), by less than 10 %; the engines' integrators differ by O(dt) there:
    # 0.1080 vs 0.1064 at dt = 0.001, 0.1072 vs 0.1073 at dt = 0.0005 (docs/sim.md): 3 % of kT allowed
    T = {e: np.mean(got["T"][e]) for e in ENGINES}
    for e in ENGINES:
        assert 1.0 < T[e] / 0.1 < 1.10, got["T"]
    assert abs(T["embedded"] - T["hoomd"]) < 0.003, got["T"]


def _boxshear_suspension(engine, seed, tmp_path, deformer="boxshear"):
    """80 colloids in a DPD solvent (L = 15), sheared to 0.6 at Mn 5.9 right after placement: the beads' edge
    speed / affine, their kinetic temperature relative to the affine profile, and the mean shear stress."""
    import gsd.hoomd

    sc = gs.Scene.from_dict({
        "name": "boxshear-suspension", "fidelity": "explicit",
        "system": {"L": 15.0, "phi": 0.1, "large_fraction": 0.0, "solvent": True}, "interactions": {"dpd": True},
        "protocol": {"seed": seed, "equilibrate": 0.1, "gelate": 0.3,
                     "shear": {"strain": 0.6, "mason": 5.9, "deformer": deformer}},
        "output": {"frame_period": 100000, "log_period": 100000, "checkpoint_period": 10**6,
                   "shear_frame_period": 40, "shear_log_period": 10}})
    res = gs.run(sc, engine=engine, out=tmp_path / f"bs-{engine}-{seed}-{deformer}")
    rate, L = sc.shear_rate, sc.system.L
    with gsd.hoomd.open(str(res.trajectory)) as f:
        fr = f[len(f) - 1]
    y = fr.particles.position[:, 1].astype(float)
    v = fr.particles.velocity.astype(float)
    m = fr.particles.mass.astype(float)
    w = fr.particles.typeid == fr.particles.typeid.max()
    edge = np.abs(y[w]) > 0.4 * L
    lag = float(np.mean(np.abs(v[w, 0][edge])) / np.mean(np.abs(rate * y[w][edge])))
    u = v[w].copy()
    u[:, 0] -= rate * y[w]
    T = float(np.mean(m[w] * np.sum(u ** 2, axis=1)) / 3)
    _, s = _log(res.log, "gelnet/strain")
    _, sxy = _log(res.log, "gelnet/shear_stress")
    return lag, T, float(np.mean(sxy[s[:, 0] > 0.2, 0]))


@pytest.mark.slow
def test_boxshear_suspension_same_on_both_engines(tmp_path):
    """Colloids in explicit solvent sheared at the paper's Mn = 5.9 with the authors' BoxShear, on their build and
    on the embedded engine's emulation. Measured (seeds 1, 2; docs/sim.md): edge layers 0.908 / 0.901 vs 0.915 /
    0.910 of the affine speed; the solvent heats to T = 1.07 / 1.09 vs 1.05 / 0.99 (10x kT; Lees-Edwards: 0.12);
    stress -0.156 / -0.130 vs -0.158 / -0.128 (Lees-Edwards: +0.41)."""
    got = {e: np.array([_boxshear_suspension(e, s, tmp_path) for s in (1, 2)]) for e in ENGINES}
    le = np.array([_boxshear_suspension("embedded", s, tmp_path, "lees-edwards") for s in (1, 2)])
    print("boxshear suspension (edge, T, stress)", {e: v.round(3).tolist() for e, v in got.items()}, le.round(3))
    e, h = got["embedded"].mean(axis=0), got["hoomd"].mean(axis=0)
    assert abs(e[0] - h[0]) < 0.03 and e[0] < 0.95
    assert abs(e[1] / h[1] - 1) < 0.2 and min(e[1], h[1]) > 5 * 0.1  # both far hotter than kT
    assert abs(e[2] - h[2]) < 0.06 and max(e[2], h[2]) < 0
    assert abs(le[:, 0].mean() - 1) < 0.02 and le[:, 1].mean() < 0.15 and le[:, 2].mean() > 0.3


STRESS_WINDOWS = ((0.0, 0.1), (0.1, 0.5), (0.5, 1.0), (1.0, 3.0))


def _boxshear_gel_breaks(engine, seed, tmp_path):
    """The L = 20 implicit gel (t = 200), relaxed 10 time units at kappa a = 10, then sheared to 3 at Mn 0.6 with
    the authors' BoxShear: fraction of the bonds at the shear's start (h <= 0.05) beyond 3/kappa = 0.3 at strains
    0.5, 1 and 3, the same at 3 in the outer and inner halves of the box along y, and the mean shear stress over the
    strain windows :data:`STRESS_WINDOWS`."""
    import gsd.hoomd

    sc = gs.Scene.from_dict({"name": "boxshear-gel", "system": {"L": 20.0},
                             "protocol": {"seed": seed, "equilibrate": 0.2, "gelate": 200.0,
                                          "shear": {"strain": 3.0, "mason": 0.6, "kappa": 10.0, "relax": 10.0,
                                                    "deformer": "boxshear"}},
                             "output": {"frame_period": 100000, "log_period": 100000, "checkpoint_period": 10**7,
                                        "shear_frame_period": 800, "shear_log_period": 40}})
    res = gs.run(sc, engine=engine, out=tmp_path / f"bsgel-{engine}-{seed}")
    with gsd.hoomd.open(str(res.trajectory)) as f:
        strain = np.array([float(fr.log["gelnet/strain"][0]) for fr in f])
    with gelnet.io.open(res.trajectory) as tr:
        frames = list(tr)
    f0 = frames[int(np.flatnonzero(strain <= 1e-9)[-1])]
    net = contact_network(f0, delta=0.05)
    # each bond's midpoint height: the outer half of the box (|y| > L/4) holds the two y faces
    mid = f0.positions[net.i, 1] + 0.5 * f0.box.minimum_image(f0.positions[net.j] - f0.positions[net.i])[:, 1]
    outer = np.abs((mid + 0.5 * f0.box.Ly) % f0.box.Ly - 0.5 * f0.box.Ly) > 0.25 * f0.box.Ly
    out = []
    for target in (0.5, 1.0, 3.0):
        fr = frames[int(np.argmin(np.abs(strain - target)))]
        d = fr.box.minimum_image(fr.positions[net.j] - fr.positions[net.i])
        broken = np.linalg.norm(d, axis=1) - fr.radii[net.i] - fr.radii[net.j] > 0.3
        out.append(float(np.mean(broken)))
    out += [float(np.mean(broken[outer])), float(np.mean(broken[~outer]))]  # at strain 3
    with gsd.hoomd.open(str(res.log)) as f:
        rows = [(float(x.log["gelnet/strain"][0]), float(x.log["gelnet/shear_stress"][0]), int(x.log["gelnet/stage"][0]))
                for x in f]
    g, sxy, stage = map(np.array, zip(*rows))
    shear = stage == stage.max()
    for lo, hi in STRESS_WINDOWS:
        sel = shear & (g > lo) & (g <= hi + 1e-9)
        out.append(float(sxy[sel].mean()))
    return out


@pytest.mark.slow
def test_boxshear_gel_breaks_alike_on_both_engines(tmp_path):
    """A sheared gel, the paper authors' shear on their build and emulated: the fraction of bonds broken at strains
    0.5, 1, 3 (and at 3 in the outer and inner halves along y) and the shear stress over strain 0-0.1, 0.1-0.5, 0.5-1,
    1-3 agree within the seed spread, and on both the bonds break at the y faces: at strain 3, 0.41 / 0.38
    (embedded / HOOMD) of the bonds in the outer half against 0.05 / 0.05 inside (seeds 1-6, session 8).

    Measured (seeds 1-6, session 8; docs/sim.md): fractions as in session 7 (seeds 1-7: embedded 0.156, 0.209,
    0.226; HOOMD 0.139, 0.193, 0.211); stress embedded 0.132 / 0.023 / 0.005 / -0.001, HOOMD 0.123 / 0.036 / 0.011 /
    -0.004 (|difference| <= 1.2 standard errors). The HOOMD stress holds the contact force since session 8 (the
    authors' virial leaves it out; without it the start-up stress reads 0.03 instead of 0.11-0.18)."""
    got = {e: np.array([_boxshear_gel_breaks(e, s, tmp_path) for s in range(1, 7)]) for e in ENGINES}
    print("boxshear gel, fraction broken at strain 0.5, 1, 3, outer/inner at 3, stress by window",
          {e: v.round(4).tolist() for e, v in got.items()})
    a, b = got["embedded"], got["hoomd"]
    se = np.sqrt(a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b))
    assert np.all(np.abs(a.mean(axis=0) - b.mean(axis=0)) <= 3 * se + 0.02), got
    assert np.all(a[:, 5] > 0.05) and np.all(b[:, 5] > 0.05)  # the start-up stress (contact force included)
    for v in (a, b):  # the failure is at the faces the box's images slide along, not in the bulk
        assert v[:, 3].mean() > 3 * v[:, 4].mean(), got


def _run_files(res):
    return res.trajectory, res.log


@pytest.mark.slow
def test_explicit_shear_of_a_solvated_gel_same_on_both_engines(tmp_path):
    """The paper's yielding stage in explicit solvent (``protocol.start``): one L = 20 implicit gel, solvated with
    rho = 3 beads, relaxed 0.5 at kappa a = 10, sheared at Mn 5.9 to strain 0.5 with the authors' BoxShear on their
    build and emulated. Same gel, independent noise: the fraction of bonds broken and the solvent temperature agree.
    Measured (session 8, strain 3, benchmarks/explicit_shear.py): broken 0.25 / 0.43 / 0.68 (HOOMD) vs 0.24 / 0.38 /
    0.66 (embedded) at strains 0.5 / 1 / 3; docs/sim.md. This test's run: broken 0.23 (embedded) vs 0.28 (HOOMD), the
    temperature over strain 0.1-0.5 1.22 vs 1.28 (kT = 0.1); 500 s."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from explicit_shear import measure, shear_scene, small_gel

    base, gel = small_gel(1, tmp_path)
    got = {}
    sc = shear_scene(base, gel, strain=0.5, mason=5.9, relax=0.5, deformer="boxshear", lubrication=True)
    got["embedded"] = measure(*_run_files(gs.run(sc, engine="embedded", out=tmp_path / "embedded")))
    with pytest.warns(gelnet.errors.GelnetWarning, match="fluctuation-dissipation"):  # their lubrication noise
        got["hoomd"] = measure(*_run_files(gs.run(sc, engine="hoomd", out=tmp_path / "hoomd")))
    print("explicit shear, broken at 0.5 and T", {e: (v["broken_0.5"], v["temperature"]) for e, v in got.items()})
    a, b = got["embedded"], got["hoomd"]
    assert 0.05 < a["broken_0.5"] < 0.5 and abs(a["broken_0.5"] - b["broken_0.5"]) < 0.08, got
    Ta, Tb = a["temperature"]["0.1-0.5"], b["temperature"]["0.1-0.5"]
    assert Ta > 0.5 and Tb > 0.5 and abs(Ta / Tb - 1) < 0.3, got  # BoxShear heats the solvent to ~10-20 kT
