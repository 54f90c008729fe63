"""Pair forces of every CM-DPD term against the formulas of issue 7 (and finite differences of the energy)."""

import math

import numpy as np
import pytest

import gelnet.sim as gs
from gelnet.sim import _kernels as K
from gelnet.sim import _reference as R
from gelnet.sim import stages
from gelnet.sim.protocol import build_system, pair_table

KT = 0.1
DT = 1e-3


def _scene(explicit=False, lubrication=True):
    d = {"system": {"L": 20.0}, "interactions": {"lubrication": lubrication}}
    if explicit:
        d["fidelity"] = "explicit"
        d["system"]["solvent"] = True
        d["interactions"]["dpd"] = True
    return gs.Scene.from_dict(d)


def _pair(scene, ti, tj, h, *, v=(0.0, 0.0, 0.0), stage=1, seed=7, step=11, direction=None, impl=K):
    """Two particles of types ti, tj at surface gap h; returns force on i (3,), energy, e (3,), virial."""
    tab, prm = pair_table(scene, stages(scene)[stage])
    a = build_system(scene)["a_type"]
    radii = np.array([a[ti], a[tj]], dtype=float)
    e = np.array([0.3, -0.5, 0.8]) if direction is None else np.asarray(direction, float)
    e = e / np.linalg.norm(e)
    r = h + radii.sum()
    pos = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3]]) 
    pos[0] += r * e  # r_ij = x_i - x_j = r e
    vel = np.zeros((2, 3))
    vel[0] = v
    force = np.zeros((2, 3))
    vir = np.zeros(6)
    box = np.array([20.0, 20.0, 20.0, 0.0])
    u = impl.pair_forces(pos, vel, np.array([ti, tj]), radii, np.array([0]), np.array([1]), box, tab, prm, seed,
                         step, force, vir, 0.0)
    return force, u, e, vir


def morse_f(h, U0, kappa=60.0):
    return 2 * kappa * U0 * (np.exp(-2 * kappa * h) - np.exp(-kappa * h))


def contact_f(h, ai, aj, fc=1e4 * KT, dc=1e-3):
    s3 = ((ai + aj) / 2) ** 3
    if h <= 0:
        return fc * (1 - h) * s3
    return fc * (1 - h / dc) ** 3 * s3 if h < dc else 0.0


@pytest.mark.parametrize("ti,tj", [(0, 0), (0, 1), (1, 1)])
@pytest.mark.parametrize("h", [-0.01, -1e-4, 3e-4, 0.0009, 0.004, 0.02, 0.06, 0.099])
def test_morse_plus_contact_against_formula(ti, tj, h):
    sc = _scene(lubrication=False)
    a = [1.0, 2.0]
    f, u, e, vir = _pair(sc, ti, tj, h)
    U0 = 1.2 * (a[ti] + a[tj]) / 2
    want = morse_f(h, U0) + contact_f(h, a[ti], a[tj])
    np.testing.assert_allclose(f[0], want * e, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f[1], -f[0], rtol=0, atol=0)
    # virial r_ij (x) F_i, r_ij = r e
    r = h + a[ti] + a[tj]
    W = r * want * np.outer(e, e)
    np.testing.assert_allclose(vir, W[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]], rtol=1e-10, atol=1e-14)


def test_morse_is_off_during_equilibration_and_cut_at_6_over_kappa():
    sc = _scene(lubrication=False)
    f, u, e, _ = _pair(sc, 0, 0, 0.02, stage=0)
    assert np.all(f == 0) and u == 0
    f, u, e, _ = _pair(sc, 0, 0, 6 / 60 + 1e-9)
    assert np.all(f == 0)
    f, u, e, _ = _pair(sc, 0, 0, 6 / 60 - 1e-6)
    assert np.linalg.norm(f[0]) > 0


@pytest.mark.parametrize("h", [-0.003, -2e-4, 2e-4, 7e-4, 0.003, 0.03, 0.08])
@pytest.mark.parametrize("ti,tj", [(0, 0), (0, 1), (1, 1)])
def test_conservative_force_is_minus_energy_gradient(ti, tj, h):
    sc = _scene(lubrication=False)
    eps = 1e-7
    _, up, _, _ = _pair(sc, ti, tj, h + eps)
    _, um, _, _ = _pair(sc, ti, tj, h - eps)
    f, _, e, _ = _pair(sc, ti, tj, h)
    fd = -(up - um) / (2 * eps)
    assert f[0] @ e == pytest.approx(fd, rel=2e-5, abs=1e-6)


@pytest.mark.parametrize("h", [0.0002, 0.0005, 0.01, 0.3, 0.9])
@pytest.mark.parametrize("ti,tj", [(0, 0), (0, 1), (1, 1)])
def test_lubrication_drag_and_its_noise(ti, tj, h):
    sc = _scene(lubrication=True)
    a = [1.0, 2.0]
    v1, v2 = np.array([0.05, -0.02, 0.03]), np.array([-0.01, 0.04, 0.02])
    f1, _, e, _ = _pair(sc, ti, tj, h, v=v1)
    f2, _, _, _ = _pair(sc, ti, tj, h, v=v2)
    mu = 3 * math.pi / 8 * 0.3 * (a[ti] + a[tj]) ** 2 / max(h, 1e-3)
    # dissipative part: -mu (e . v_ij) e, same noise in both calls
    np.testing.assert_allclose(f1[0] - f2[0], -mu * (e @ (v1 - v2)) * e, rtol=1e-9, atol=1e-12)
    # random part: sqrt(2 kT mu / dt) theta e with the pair's noise
    f0, _, _, _ = _pair(sc, ti, tj, h)
    theta = R.pair_noise(7, 11, 0, 1)[0]
    cons = morse_f(h, 1.2 * (a[ti] + a[tj]) / 2) if h < 0.1 else 0.0
    cons += contact_f(h, a[ti], a[tj])
    np.testing.assert_allclose(f0[0], (cons + math.sqrt(2 * KT * mu / DT) * theta) * e, rtol=1e-9, atol=1e-12)


def test_lubrication_is_cut_at_its_cutoff():
    sc = _scene(lubrication=True)
    f, _, _, _ = _pair(sc, 0, 0, 1.0 + 1e-9, v=(0.1, 0, 0))
    assert np.all(f == 0)


@pytest.mark.parametrize("a_col,tc", [(1.0, 0), (2.0, 1)])
def test_colloid_solvent_dpd_terms(a_col, tc):
    sc = _scene(explicit=True, lubrication=False)
    rsc = (1 + a_col**3) ** (1 / 3)
    hc = rsc - a_col
    assert hc == pytest.approx({1.0: 0.260, 2.0: 0.080}[a_col], abs=1e-3)
    for h in (0.1 * hc, 0.5 * hc, 0.95 * hc):
        v1, v2 = np.array([0.3, -0.2, 0.1]), np.zeros(3)
        f1, u1, e, _ = _pair(sc, tc, 2, h, v=v1)
        f2, _, _, _ = _pair(sc, tc, 2, h, v=v2)
        w = 1 - h / hc
        np.testing.assert_allclose(f1[0] - f2[0], -4.5 * w * w * (e @ v1) * e, rtol=1e-9, atol=1e-12)
        theta = R.pair_noise(7, 11, 0, 1)[0]
        A = 25 * KT / rsc
        np.testing.assert_allclose(f2[0], (A * w + math.sqrt(2 * KT * 4.5 * w * w / DT) * theta) * e, rtol=1e-9)
    f, _, _, _ = _pair(sc, tc, 2, hc + 1e-9, v=(0.3, 0, 0))
    assert np.all(f == 0)


def test_solvent_solvent_dpd_and_energy_gradient():
    sc = _scene(explicit=True, lubrication=False)
    for r in (0.2, 0.6, 0.99):
        f, u, e, _ = _pair(sc, 2, 2, r)
        theta = R.pair_noise(7, 11, 0, 1)[0]
        w = 1 - r
        np.testing.assert_allclose(f[0], (25 * KT * w + math.sqrt(2 * KT * 4.5 * w * w / DT) * theta) * e, rtol=1e-9)
        eps = 1e-6
        up = _pair(sc, 2, 2, r + eps)[1]
        um = _pair(sc, 2, 2, r - eps)[1]
        assert -(up - um) / (2 * eps) == pytest.approx(25 * KT * w, rel=1e-6)


def test_colloid_colloid_dpd_dissipation_on_h():
    sc = _scene(explicit=True, lubrication=False)
    for h in (0.2, 0.7):
        v1 = np.array([0.1, 0.2, -0.3])
        f1, _, e, _ = _pair(sc, 0, 1, h, v=v1)
        f2, _, _, _ = _pair(sc, 0, 1, h)
        np.testing.assert_allclose(f1[0] - f2[0], -4.5 * (1 - h) ** 2 * (e @ v1) * e, rtol=1e-9, atol=1e-12)


def test_three_particles_sum_pair_formulas(rng):
    sc = _scene(lubrication=True)
    tab, prm = pair_table(sc, stages(sc)[1])
    radii = np.array([1.0, 1.0, 2.0])
    typ = np.array([0, 0, 1])
    # a triangle with every gap in the Morse/contact range (sides from the law of cosines), randomly rotated
    d01, d02, d12 = 2 + rng.uniform(-2e-4, 0.05), 3 + rng.uniform(-2e-4, 0.05), 3 + rng.uniform(-2e-4, 0.05)
    cosA = (d01**2 + d02**2 - d12**2) / (2 * d01 * d02)
    pos = np.array([[0, 0, 0], [d01, 0, 0], [d02 * cosA, d02 * np.sqrt(1 - cosA**2), 0.0]])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pos = pos @ q.T
    pos += rng.uniform(-5, 5, 3)
    vel = rng.normal(0, 0.1, (3, 3))
    force = np.zeros((3, 3))
    vir = np.zeros(6)
    box = np.array([20.0, 20.0, 20.0, 0.0])
    pi, pj = np.array([0, 0, 1]), np.array([1, 2, 2])
    K.pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, 5, 9, force, vir, 0.0)
    want = np.zeros((3, 3))
    for i, j in zip(pi, pj):
        d = pos[i] - pos[j]
        r = np.linalg.norm(d)
        e = d / r
        h = r - radii[i] - radii[j]
        f = contact_f(h, radii[i], radii[j])
        if h < 0.1:
            f += morse_f(h, 1.2 * (radii[i] + radii[j]) / 2)
        mu = 3 * math.pi / 8 * 0.3 * (radii[i] + radii[j]) ** 2 / max(h, 1e-3)
        f += -mu * (e @ (vel[i] - vel[j])) + math.sqrt(2 * KT * mu / DT) * R.pair_noise(5, 9, i, j)[0]
        want[i] += f * e
        want[j] -= f * e
    np.testing.assert_allclose(force, want, rtol=1e-9, atol=1e-9)
    assert np.abs(force.sum(axis=0)).max() < 1e-12 * np.abs(force).max()


@pytest.mark.parametrize("explicit", [False, True])
def test_numba_pair_forces_match_reference(seed, explicit):
    rng = np.random.default_rng(seed)
    sc = _scene(explicit=explicit, lubrication=True)
    tab, prm = pair_table(sc, stages(sc)[1])
    L = 12.0
    n = 160
    typ = rng.integers(0, 3 if explicit else 2, n)
    a = np.array([1.0, 2.0, 0.0])
    radii = a[typ]
    pos = (rng.random((n, 3)) - 0.5) * L
    vel = rng.normal(0, 0.2, (n, 3))
    box = np.array([L, L, L, rng.uniform(-0.5, 0.5)])
    pos[:, 0] += box[3] * pos[:, 1]
    pi, pj = K.build_pairs(pos, typ, radii, box, tab, 0.3)
    ri, rj = R.build_pairs(pos, typ, radii, box, tab, 0.3)
    # the numba list holds (finder, partner) grouped by finder; the reference (i < j): compare unordered pairs
    assert np.all(np.diff(pi) >= 0)
    assert sorted(zip(np.minimum(pi, pj), np.maximum(pi, pj))) == sorted(zip(ri, rj))
    f1, f2 = np.zeros((n, 3)), np.zeros((n, 3))
    v1, v2 = np.zeros(6), np.zeros(6)
    rate = rng.uniform(-2, 2)
    e1 = K.pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, seed, 3, f1, v1, rate)
    e2 = R.pair_forces(pos, vel, typ, radii, ri, rj, box, tab, prm, seed, 3, f2, v2, rate)
    scale = np.abs(f1).max()
    np.testing.assert_allclose(f1, f2, rtol=1e-9, atol=1e-10 * scale)
    np.testing.assert_allclose(v1, v2, rtol=1e-9, atol=1e-9 * np.abs(v1).max())
    assert e1 == pytest.approx(e2, rel=1e-9, abs=1e-9)
    l1 = np.zeros((n, 3))
    l2 = np.zeros((n, 3))
    zeta = 6 * np.pi * 0.3 * radii
    K.langevin_forces(pos, vel, zeta, KT, DT, 0.7, seed, 4, l1)
    R.langevin_forces(pos, vel, zeta, KT, DT, 0.7, seed, 4, l2)
    np.testing.assert_allclose(l1, l2, rtol=1e-12, atol=1e-12)


def test_noise_is_symmetric_unit_variance_and_decorrelated():
    i = np.arange(20000)
    j = (i * 7919 + 13) % 20011
    a = R.pair_noise(3, 17, i, j)
    b = R.pair_noise(3, 17, j, i)
    np.testing.assert_array_equal(a, b)
    assert abs(a.mean()) < 0.05 and abs(a.var() - 1) < 0.05
    c = R.pair_noise(3, 18, i, j)
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.05
    x = R.particle_noise(3, 17, 30000)
    assert np.all(np.abs(x.mean(axis=0)) < 0.04) and np.all(np.abs(x.var(axis=0) - 1) < 0.04)
    assert np.abs(np.corrcoef(x.T) - np.eye(3)).max() < 0.04
    assert np.abs(x).max() <= math.sqrt(3)
    assert K.pair_noise(3, 17, int(i[5]), int(j[5])) == a[5]


def test_dissipation_across_the_lees_edwards_boundary_sees_the_streaming_image():
    """Across the y face the image of j streams with v_j + rate Ly: two particles moving with the flow
    u = rate y feel the drag of the affine relative velocity rate * dy, as in the bulk."""
    sc = _scene(lubrication=True)
    tab, prm = pair_table(sc, stages(sc)[1])
    L, rate, xy = 20.0, 1.3, 0.3
    box = np.array([L, L, L, xy])
    radii = np.array([1.0, 1.0])
    # i just below the top face, j just above the bottom face: the image of j (x_j + a2) is i's neighbour
    pos = np.array([[0.0, L / 2 - 1.01, 0.0], [0.0, -L / 2 + 1.01, 0.0]])
    pos[1, 0] = pos[0, 0] - xy * L + 0.5
    d = np.array([-0.5, -2.02, 0.0])  # x_i - (x_j + a2)
    e = d / np.linalg.norm(d)
    h = np.linalg.norm(d) - 2.0
    mu = 3 * math.pi / 8 * 0.3 * 4 / h
    vel = np.zeros((2, 3))
    vel[:, 0] = rate * pos[:, 1]  # streaming velocity of each particle
    f0 = np.zeros((2, 3))
    K.pair_forces(pos, np.zeros((2, 3)), np.array([0, 0]), radii, np.array([0]), np.array([1]), box, tab, prm, 1, 2,
                  f0, np.zeros(6), 0.0)
    want = f0[0] - mu * (e @ np.array([rate * d[1], 0.0, 0.0])) * e
    for impl in (K, R):
        f = np.zeros((2, 3))
        impl.pair_forces(pos, vel, np.array([0, 0]), radii, np.array([0]), np.array([1]), box, tab, prm, 1, 2,
                         f, np.zeros(6), rate)
        np.testing.assert_allclose(f[0], want, rtol=1e-10, atol=1e-10)
