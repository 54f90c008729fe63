"""Multi-threaded kernels: the multi-type pair list against brute force, results independent of the thread count,
and ``pair_forces_on`` (the engine interface) against the numpy reference."""

import numba
import numpy as np
import pytest

import gelnet
import gelnet.sim as gs
from gelnet.sim import Stage, stages
from gelnet.sim.engines import embedded as E
from gelnet.sim import _kernels as K
from gelnet.sim import _reference as R
from gelnet.sim.engines.embedded import pair_forces_on
from gelnet.sim.protocol import build_system, pair_table

from .conftest import tiny

TWO = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has a single thread here")


def _scene(explicit=True, lubrication=False, a_large=2.0):
    d = {"system": {"L": 20.0, "a_large": a_large}, "interactions": {"lubrication": lubrication}}
    if explicit:
        d["fidelity"] = "explicit"
        d["system"]["solvent"] = True
        d["interactions"]["dpd"] = True
    return gs.Scene.from_dict(d)


def _config(rng, L, n_col, rho, explicit=True, xy=None, a_large=2.0):
    """Colloids (S, L) and beads at density ``rho`` at random in a tilted periodic box (overlaps allowed)."""
    nw = int(rho * L**3) if explicit else 0
    typ = np.r_[rng.integers(0, 2, n_col), np.full(nw, 2)].astype(np.int64)
    a = np.array([1.0, a_large, 0.0])
    radii = a[typ]
    xy = rng.uniform(-0.5, 0.5) if xy is None else xy
    box = np.array([L, L, L, xy])
    s = rng.random((len(typ), 3)) - 0.5
    pos = np.c_[s[:, 0] * L + xy * s[:, 1] * L, s[:, 1] * L, s[:, 2] * L]
    vel = rng.normal(0, 0.3, pos.shape)
    return pos, vel, typ, radii, box


def _unordered(pi, pj):
    return sorted(zip(np.minimum(pi, pj).tolist(), np.maximum(pi, pj).tolist()))


@pytest.mark.parametrize("L,n_col,skin,lub", [(9.0, 12, 0.25, False), (7.3, 6, 0.4, True), (5.0, 3, 0.3, False)])
def test_multi_type_pair_list_equals_brute_force(seed, L, n_col, skin, lub):
    """Beads and colloids in tilted boxes, including boxes so small that stencils wrap round (L = 5)."""
    rng = np.random.default_rng(seed)
    sc = _scene(lubrication=lub)
    for stage in stages(sc)[:2]:
        tab, _ = pair_table(sc, stage)
        pos, _, typ, radii, box = _config(rng, L, n_col, 1.5)
        pi, pj = K.build_pairs(pos, typ, radii, box, tab, skin)
        ri, rj = R.build_pairs(pos, typ, radii, box, tab, skin)
        assert np.all(np.diff(pi) >= 0)  # grouped by finder
        assert np.all(pi != pj)
        got = _unordered(pi, pj)
        assert len(set(got)) == len(got)  # each pair once
        assert got == _unordered(ri, rj)


def test_implicit_pair_list_with_colloids_only(seed):
    rng = np.random.default_rng(seed)
    sc = _scene(explicit=False, lubrication=True)
    tab, _ = pair_table(sc, stages(sc)[1])
    pos, _, typ, radii, box = _config(rng, 16.0, 300, 0.0, explicit=False)
    pi, pj = K.build_pairs(pos, typ, radii, box, tab, 0.4)
    ri, rj = R.build_pairs(pos, typ, radii, box, tab, 0.4)
    assert _unordered(pi, pj) == _unordered(ri, rj)


@TWO
def test_kernels_give_the_same_bits_on_one_and_two_threads(seed):
    rng = np.random.default_rng(seed)
    sc = _scene(lubrication=True)
    tab, prm = pair_table(sc, stages(sc)[1])
    pos, vel, typ, radii, box = _config(rng, 11.0, 20, 3.0)
    zeta = np.where(typ == 2, 0.0, 2.0)
    out = []
    k = numba.get_num_threads()
    try:
        for nth in (1, 2):
            numba.set_num_threads(nth)
            pi, pj = K.build_pairs(pos, typ, radii, box, tab, 0.25)
            f = np.zeros_like(pos)
            w = np.zeros(6)
            e = K.compute_forces(pos, vel, typ, radii, zeta, pi, pj, box, tab, prm, 0.7, seed, 5, f, w)
            out.append((pi, pj, f, w, e))
    finally:
        numba.set_num_threads(k)
    (a, b) = out
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # and the numbers are right: against the numpy reference (forces on each particle summed in another order)
    ri, rj = R.build_pairs(pos, typ, radii, box, tab, 0.25)
    f2 = np.zeros_like(pos)
    w2 = np.zeros(6)
    R.pair_forces(pos, vel, typ, radii, ri, rj, box, tab, prm, seed, 5, f2, w2, 0.7)
    R.langevin_forces(pos, vel, zeta, prm[3], prm[4], 0.7, seed, 5, f2)
    np.testing.assert_allclose(a[2], f2, rtol=1e-9, atol=1e-9 * np.abs(f2).max())
    np.testing.assert_allclose(a[3], w2, rtol=1e-9, atol=1e-9 * np.abs(w2).max())


def _dpd_state(seed, L=10.0):
    rng = np.random.default_rng(seed)
    sc = _scene()
    st = stages(sc)[1]
    tab, prm = pair_table(sc, st)
    s = build_system(sc)
    a = s["a_type"]
    # beads on a jittered lattice (no huge initial overlaps), two colloids; velocities thermal, zero momentum
    m = int(round((3 * L**3) ** (1 / 3)))
    g = (np.arange(m) + 0.5) / m * L - L / 2
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.uniform(-0.1, 0.1, (m**3, 3))
    far = np.linalg.norm(pos - [[0, 0, 0]], axis=1) > 1.0
    far &= np.linalg.norm(pos - [[L / 4, L / 4, 0]], axis=1) > 2.0
    pos = np.r_[[[0.0, 0.0, 0.0], [L / 4, L / 4, 0.0]], pos[far]]
    typ = np.r_[0, 1, np.full(far.sum(), 2)].astype(np.int64)
    radii = np.asarray(a, float)[typ]
    mass = np.where(typ == 2, 1.0, 3 * 4 / 3 * np.pi * radii**3)
    vel = rng.normal(0, 1, pos.shape) * np.sqrt(0.1 / mass)[:, None]
    vel -= (mass[:, None] * vel).sum(0) / mass.sum()
    return dict(pos=pos, vel=vel, typ=typ, radii=radii, mass=mass, tab=tab, prm=prm, box=np.array([L, L, L, 0.0]))


def _run_kernel(d, nsteps, rate, seed):
    pos, vel = d["pos"].copy(), d["vel"].copy()
    n = len(pos)
    box = d["box"].copy()
    force = np.zeros((n, 3))
    image = np.zeros((n, 3), dtype=np.int64)
    disp = np.zeros((n, 3))
    zeta = np.zeros(n)
    virial = np.zeros(6)
    state = np.array([0.0, rate, 0.0, 0.0, 0.0, 0.0])
    pi, pj = K.build_pairs(pos, d["typ"], d["radii"], box, d["tab"], 0.25)
    K.compute_forces(pos, vel, d["typ"], d["radii"], zeta, pi, pj, box, d["tab"], d["prm"], rate, seed, 0, force,
                     virial)
    pi, pj = K.run_steps(pos, vel, force, image, d["typ"], d["radii"], d["mass"], zeta, pi, pj, disp, box, d["tab"],
                         d["prm"], state, seed, 0, nsteps, 0.25, virial)
    return pos, vel, force, image, pi, pj, box, state, virial


@TWO
def test_run_steps_same_trajectory_on_one_and_two_threads_and_momentum_is_conserved(seed):
    d = _dpd_state(seed)
    rate = 0.5
    k = numba.get_num_threads()
    try:
        runs = []
        for nth in (1, 2):
            numba.set_num_threads(nth)
            runs.append(_run_kernel(d, 150, rate, seed % 2**31))
    finally:
        numba.set_num_threads(k)
    for x, y in zip(*runs):
        np.testing.assert_array_equal(x, y)
    pos, vel, *_, state, _ = runs[1]
    assert state[3] >= 1 and state[5] == 0  # rebuilt the list at least once, no tilt flip in 0.15 strain
    # pairwise forces, symmetric noise, no Langevin: total momentum is constant up to rounding. Under
    # Lees-Edwards each crossing of a y face remaps v_x by -+ rate Ly (image n_y +-1): the lab momentum
    # sum m (v_x + n_y rate Ly) is the conserved one
    m = d["mass"]
    dp = (m[:, None] * vel).sum(0) - (m[:, None] * d["vel"]).sum(0)
    dp[0] += rate * d["box"][1] * (m * runs[1][3][:, 1]).sum()
    scale = np.sqrt(m.sum() * 0.1)  # thermal momentum scale sqrt(sum m kT)
    assert np.abs(dp).max() < 1e-10 * scale


@TWO
def test_engine_run_is_thread_count_independent(tmp_path, seed, monkeypatch):
    """The whole engine (threads forced on for a small system) writes the same files on 1 and 2 threads."""
    monkeypatch.setattr(E, "PARALLEL_MIN_PARTICLES", 0)
    sc = tiny(**{"protocol.seed": seed % 2**31, "protocol.equilibrate": 0.05, "protocol.gelate": 0.15,
                 "protocol.shear": {"strain": 0.15, "rate": 1.0}, "interactions.lubrication": True,
                 "output.frame_period": 50, "output.log_period": 25})
    k = numba.get_num_threads()
    res = []
    try:
        for nth in (1, 2):
            numba.set_num_threads(nth)
            res.append(gs.run(sc, out=tmp_path / f"t{nth}"))
    finally:
        numba.set_num_threads(k)
    import gsd.hoomd

    with gsd.hoomd.open(str(res[0].trajectory)) as a, gsd.hoomd.open(str(res[1].trajectory)) as b:
        assert len(a) == len(b) > 3
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x.particles.position, y.particles.position)
            np.testing.assert_array_equal(x.particles.velocity, y.particles.velocity)
            for key in x.log:
                np.testing.assert_array_equal(x.log[key], y.log[key])
    with np.load(res[0].directory / "checkpoint.npz") as ca, np.load(res[1].directory / "checkpoint.npz") as cb:
        for key in ("pos", "vel", "force", "state", "pi", "pj"):
            np.testing.assert_array_equal(ca[key], cb[key])


@pytest.mark.parametrize("explicit,lub", [(True, False), (True, True), (False, True)])
def test_pair_forces_on_matches_reference_without_noise(seed, explicit, lub):
    rng = np.random.default_rng(seed)
    sc = _scene(explicit=explicit, lubrication=lub)
    for st in (stages(sc)[1], Stage("shear", 1, 0.1, 1.2, 60.0, 1.3)):
        pos, vel, typ, radii, b = _config(rng, 9.0, 25, 1.0 if explicit else 0.0, explicit=explicit)
        box = gelnet.Box(b[0], b[1], b[2], xy=b[3])
        f, w = pair_forces_on(sc, st, pos, typ, box, vel=vel)
        tab, prm = pair_table(sc, st)
        prm[3] = 0.0
        ri, rj = R.build_pairs(pos, typ, radii, b, tab, 0.0)
        f2, w2 = np.zeros_like(pos), np.zeros(6)
        R.pair_forces(pos, vel, typ, radii, ri, rj, b, tab, prm, 0, 0, f2, w2, st.rate)
        np.testing.assert_allclose(f, f2, rtol=1e-9, atol=1e-9 * np.abs(f2).max())
        np.testing.assert_allclose(w, w2, rtol=1e-9, atol=1e-9 * np.abs(w2).max())
        assert np.abs(f.sum(0)).max() < 1e-9 * np.abs(f).max()
        # deterministic: no noise (kT = 0 in the amplitude only), zero velocity means conservative forces only
        f0, _ = pair_forces_on(sc, st, pos, typ, box)
        f00, _ = pair_forces_on(sc, st, pos, typ, box, vel=np.zeros_like(pos))
        np.testing.assert_array_equal(f0, f00)


def test_pair_forces_on_two_beads_and_validation():
    sc = _scene()
    st = stages(sc)[1]
    box = gelnet.Box.cube(20.0)
    pos = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]])
    f, w = pair_forces_on(sc, st, pos, [2, 2], box, vel=[[0.1, 0, 0], [-0.1, 0, 0]])
    wgt = 1 - 0.6
    # A = 25 kT (kT = 0.1), gamma = 4.5, e . v_ij = 0.2; no noise
    want = 25 * 0.1 * wgt - 4.5 * wgt**2 * 0.2
    np.testing.assert_allclose(f, [[want, 0, 0], [-want, 0, 0]], rtol=1e-12)
    np.testing.assert_allclose(w, [0.6 * want, 0, 0, 0, 0, 0], rtol=1e-12)
    with pytest.raises(gelnet.errors.InvalidInputError, match="typ"):
        pair_forces_on(sc, st, pos, [2, 5], box)
    with pytest.raises(gelnet.errors.InvalidInputError, match="box"):
        pair_forces_on(sc, st, pos, [2, 2], gelnet.Box(20, 20, 20, xz=0.1))


def test_thread_tuner_picks_the_faster_count_and_reprobes():
    t = E._ThreadTuner()
    times = {2: 1e-3, 1: 4e-3}  # two threads faster
    picks = []
    for _ in range(40):
        k = t.pick(2)
        picks.append(k)
        t.record(k, times[k])
    assert picks[:4] == [2, 2, 1, 1]  # first slice of each count (may compile) is not recorded
    assert picks[4:].count(2) > 30 and 1 in picks[10:]  # mostly the faster, the other re-probed now and then
    assert t.slice_steps(2) == int(0.25 / 1e-3) and t.slice_steps(1) == int(0.25 / 4e-3)
    times = {2: 9e-3, 1: 4e-3}  # the machine got loaded: the estimate follows and the choice flips
    for _ in range(40):
        k = t.pick(2)
        t.record(k, times[k])
    assert t.pick(2) == 1 or t.pick(2) == 1
