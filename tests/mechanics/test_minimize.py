"""FIRE minimisation: numba force loop against its numpy reference, convergence, errors, Hessian report."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import InvalidInputError, NotConvergedError
from gelnet.mechanics import HarmonicRepulsion, HarmonicSpring, Morse, minimize
from gelnet.mechanics._fire_kernels import pair_forces_numba, pair_forces_numpy
from gelnet.topology import contact_network

from mechanics.mech_reference import morse_model, sticky_gel


def test_numba_force_loop_matches_numpy(any_box, rng):
    n = 150
    pos = any_box.cartesian(rng.random((n, 3)) - 0.5)
    radii = np.where(rng.random(n) < 0.5, 0.5, 1.0)
    i, j = np.triu_indices(n, 1)
    keep = rng.random(len(i)) < 0.05
    i, j = i[keep], j[keep]
    pot = Morse(kappa=2.0, cutoff=3.0) + HarmonicRepulsion(k=5.0) + HarmonicSpring(k=0.1, rest=0.2, cutoff=1.0)
    terms = np.array(pot._terms(), dtype=float)
    args = (pos, i, j, radii, any_box.matrix, any_box.inverse, np.array(any_box.periodic), terms)
    with np.errstate(over="ignore"):
        f1, e1 = pair_forces_numba(*args)
        f2, e2 = pair_forces_numpy(*args)
    np.testing.assert_allclose(f1, f2, rtol=1e-10, atol=1e-10 * np.abs(f2).max())
    assert e1 == pytest.approx(e2, rel=1e-10)


def test_dimer_goes_to_contact():
    f = gelnet.Frame([[0, 0, 0], [2.03, 0.01, 0]], 1.0, gelnet.Box.cube(10))
    res = minimize(f, potential=Morse(D0=1.0, kappa=60.0), fmax=1e-10)
    d = np.linalg.norm(res.frame.positions[1] - res.frame.positions[0])
    assert d == pytest.approx(2.0, abs=1e-12)
    assert res.energy == pytest.approx(-1.0, rel=1e-12)
    assert res.n_negative == 0 and res.is_minimum
    np.testing.assert_allclose(np.sort(res.eigenvalues)[-1], 2 * 2 * 60.0**2, rtol=1e-8)  # 2 U''(0) for a dimer


@pytest.mark.parametrize("method", ["numba", "numpy"])
def test_sticky_gel_quench_is_a_minimum(method, seed):
    frame = sticky_gel(150, phi=0.15, seed=seed, gap=0.005)  # gaps open: away from force balance
    pot = Morse()
    res = minimize(frame, potential=pot, fmax=1e-8, method=method)
    assert res.n_newton > 0  # default polish="newton"
    assert res.converged and res.max_force <= 1e-8
    # forces from an independent model on the contacts within the Morse range
    net = contact_network(res.frame, delta=pot.range)
    model = morse_model(res.frame.box, res.frame.radii, net.i, net.j, pot.kappa)
    g = model.gradient(res.frame.positions.ravel()).reshape(-1, 3)
    assert np.sqrt((g**2).sum(axis=1)).max() < 1e-7
    assert res.n_negative == 0 and res.eigenvalues.min() > -1e-6
    assert res.energy == pytest.approx(model.energy(res.frame.positions.ravel()), rel=1e-10)


def test_numba_and_numpy_fire_agree(seed):
    frame = sticky_gel(60, phi=0.15, seed=seed, gap=0.005)
    kw = dict(potential=Morse(), fmax=1e-9, eigenvalues=0, polish=None)  # FIRE alone
    a = minimize(frame, method="numba", **kw)
    b = minimize(frame, method="numpy", **kw)
    assert a.energy == pytest.approx(b.energy, rel=1e-9)


def test_not_converged_and_fixed_network():
    f = gelnet.Frame([[0, 0, 0], [2.03, 0, 0], [0, 2.05, 0]], 1.0, gelnet.Box.cube(10))
    with pytest.raises(NotConvergedError, match="did not converge"):
        minimize(f, potential=Morse(), max_steps=3)
    res = minimize(f, potential=Morse(), max_steps=3, check=False, eigenvalues=0)
    assert not res.converged and res.n_steps == 3
    net = contact_network(f, delta=0.1)
    spring = minimize(f, potential=HarmonicSpring(k=1.0), network=net, fmax=1e-10)
    h = contact_network(spring.frame, delta=0.1).h
    np.testing.assert_allclose(h, 0.0, atol=1e-9)
    with pytest.raises(InvalidInputError, match="finite range"):
        minimize(f, potential=HarmonicSpring(k=1.0))
