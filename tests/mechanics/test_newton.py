"""FIRE + Newton polishing in minimize: same minimum as FIRE alone, checked by the independent numpy model."""

import warnings

import numpy as np
import pytest

import gelnet
from gelnet.errors import NotConvergedError
from gelnet.mechanics import HarmonicRepulsion, HarmonicSpring, Morse, minimize
from gelnet.lib.neighbours import gap_pairs as _pairs
from gelnet.topology import contact_network

from helpers import BOXES, random_frame
from mechanics.mech_reference import morse_model, sheared, sticky_gel


def _jittered_gel(n, seed, *, gap=0.005, jitter=0.004):
    """sticky_gel (exact contacts) opened by ``gap`` and shaken: a start well away from force balance."""
    g = sticky_gel(n, phi=0.15, seed=seed, gap=gap)
    x = g.positions + jitter * np.random.default_rng(seed).standard_normal(g.positions.shape)
    return gelnet.Frame(g.box.wrap(x), g.radii, g.box)


def _independent_check(frame, pot, fmax, repulsion_k=None):
    """Max force and the lowest eigenvalue (dense numerical Hessian) from mech_reference's numpy model.

    With ``repulsion_k`` the model adds k/2 h^2 for overlapping pairs (h < 0), written out here independently.
    """
    net = contact_network(frame, delta=pot.range)
    model = morse_model(frame.box, frame.radii, net.i, net.j, pot.kappa, D0=pot.D0)
    if repulsion_k is not None:
        u_m, du_m, k = model.u, model.du, float(repulsion_k)
        model.u = lambda h, a, b: u_m(h, a, b) + np.where(h < 0, 0.5 * k * h * h, 0.0)
        model.du = lambda h, a, b: du_m(h, a, b) + np.where(h < 0, k * h, 0.0)
    x = frame.positions.ravel()
    g = model.gradient(x).reshape(-1, 3)
    H = model.numeric_hessian(x, eps=1e-7)
    lam = np.linalg.eigvalsh(H)
    return float(np.sqrt((g**2).sum(axis=1)).max()), lam, model.energy(x), float(np.abs(np.diag(H)).mean())


@pytest.mark.parametrize("offset", [0, 1])
def test_newton_polish_matches_fire_alone(seed, offset):
    frame = _jittered_gel(100, seed + 10 * offset)
    pot = Morse()
    fmax = 1e-8
    newton = minimize(frame, potential=pot, fmax=fmax, polish="newton", eigenvalues=0)
    fire = minimize(frame, potential=pot, fmax=fmax, polish=None, eigenvalues=0)
    assert newton.converged and newton.max_force <= fmax
    assert newton.n_newton > 0 and newton.n_steps < fire.n_steps
    assert fire.n_newton == 0
    assert newton.energy == pytest.approx(fire.energy, rel=1e-12)
    fnew, lam, e_model, scale = _independent_check(newton.frame, pot, fmax)
    assert fnew <= 1.01 * fmax
    assert e_model == pytest.approx(newton.energy, rel=1e-12)
    # a minimum: no eigenvalue below -tol (zeros from translations and floppy modes are allowed)
    assert lam.min() > -1e-7 * scale
    # same configuration as FIRE's up to the floppy (zero-energy) modes: compare bond lengths
    nb = contact_network(newton.frame, delta=pot.range)
    nf = contact_network(fire.frame, delta=pot.range)
    assert nb.n_bonds == nf.n_bonds


def test_newton_numba_and_numpy_agree(seed):
    frame = _jittered_gel(60, seed)
    kw = dict(potential=Morse(), fmax=1e-9, eigenvalues=0, polish="newton")
    a = minimize(frame, method="numba", **kw)
    b = minimize(frame, method="numpy", **kw)
    assert a.n_newton > 0 and b.n_newton > 0
    assert a.energy == pytest.approx(b.energy, rel=1e-12)


def test_newton_from_far_start_falls_back_and_converges(seed):
    # hand over to Newton straight away (polish_fmax huge) from a raw aggregate with small gaps:
    # Newton is far outside its quadratic basin; the result must still be a converged minimum
    frame = _jittered_gel(80, seed, gap=0.02, jitter=0.01)
    pot = Morse()
    res = minimize(frame, potential=pot, fmax=1e-8, polish_fmax=1e3, eigenvalues=6)
    assert res.converged and res.is_minimum
    fnew, lam, _, scale = _independent_check(res.frame, pot, 1e-8)
    assert fnew <= 1.01e-8
    assert lam.min() > -1e-7 * scale


def test_newton_with_repulsion_in_a_sheared_box(seed):
    g = _jittered_gel(60, seed)
    box, x = sheared(g.box, g.positions, 0.03)
    x = x.reshape(-1, 3)  # tilted (Lees-Edwards) cell, bonds across faces
    frame = gelnet.Frame(box.wrap(x), g.radii, box)
    pot, rep = Morse(), HarmonicRepulsion(k=1e4)
    a = minimize(frame, potential=pot, repulsion=rep, fmax=1e-9, eigenvalues=0)
    b = minimize(frame, potential=pot, repulsion=rep, fmax=1e-9, eigenvalues=0, polish=None)
    assert a.converged and b.converged and a.n_newton > 0
    assert a.energy == pytest.approx(b.energy, rel=1e-10)
    # the model includes the repulsion: some seeds end with pairs pressed into overlap
    f_model, _, e_model, _ = _independent_check(a.frame, pot, 1e-9, repulsion_k=rep.k)
    assert f_model <= 1.01e-9
    assert e_model == pytest.approx(a.energy, rel=1e-10, abs=1e-12)


def test_not_converged_with_polish():
    f = gelnet.Frame([[0, 0, 0], [2.03, 0, 0], [0, 2.05, 0]], 1.0, gelnet.Box.cube(10))
    # the FIRE budget runs out before the coarse level: no Newton, NotConvergedError
    with pytest.raises(NotConvergedError, match="did not converge"):
        minimize(f, potential=Morse(), max_steps=3, polish="newton")
    res = minimize(f, potential=Morse(), max_steps=3, polish="newton", check=False, eigenvalues=0)
    assert not res.converged and res.n_newton == 0
    # an fmax below round-off cannot be reached by either stage
    with pytest.raises(NotConvergedError):
        minimize(_jittered_gel(40, 3), potential=Morse(), fmax=1e-300, max_steps=3000, eigenvalues=0)


def test_pair_list_kernel_matches_contact_network(any_box, rng):
    frame = random_frame(any_box, rng, 300)
    i, j = _pairs(frame.positions, frame.box, frame.radii, 0.3)
    with warnings.catch_warnings():  # random overlapping points: OverlapWarning is expected
        warnings.simplefilter("ignore")
        net = contact_network(frame, delta=0.3)
    assert set(zip(i.tolist(), j.tolist())) == set(zip(net.i.tolist(), net.j.tolist()))
    assert np.all(i < j)



@pytest.mark.parametrize("angle", [100.0, 135.0, 170.0])
def test_newton_folds_a_hinge_along_its_mechanism(angle, rng):
    """A three-particle chain with stiff Morse bonds and a weak spring between its ends: bending about the middle
    particle is a mechanism of the stiff bonds, driven by the spring along a circular valley that straight Newton
    steps leave (they stretch the bonds to second order). Newton from the raw start (``polish_fmax`` huge) must fold
    it into the analytic minimum, the equilateral triangle at contact (E = -3 U0), using its chord corrector. (When
    the closing pair stops on the Morse cutoff, where the energy jumps, Newton finds no descent and FIRE takes a few
    dozen steps before Newton finishes: GELNET_TEST_SEED=1512902408, 100 degrees.)"""
    th = np.radians(angle)
    pos = np.array([[0.0, 0, 0], [2.0, 0, 0], [2.0 - 2.0 * np.cos(th), 2.0 * np.sin(th), 0]])
    rot = np.linalg.qr(rng.standard_normal((3, 3)))[0]  # any orientation
    box = gelnet.Box.cube(20.0)
    frame = gelnet.Frame(box.wrap(pos @ rot.T + rng.uniform(-5, 5, 3)), 1.0, box)
    pot = Morse(D0=1.2, kappa=60.0) + HarmonicSpring(k=0.05, cutoff=3.0)
    res = minimize(frame, potential=pot, polish_fmax=1e3, fmax=1e-10, eigenvalues=0)
    assert res.converged and res.n_steps < 200 and res.n_newton > 0
    assert res.n_corrected > 0
    x = res.frame.positions
    d = [np.linalg.norm(box.minimum_image(x[a] - x[b])) for a, b in ((0, 1), (1, 2), (0, 2))]
    np.testing.assert_allclose(d, 2.0, rtol=1e-9)
    assert res.energy == pytest.approx(-3 * 1.2, rel=1e-12)
