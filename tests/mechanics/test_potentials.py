"""Pair potentials: analytic U', U'' against central differences; size weighting; cutoffs."""

import numpy as np
import pytest

from gelnet.errors import InvalidInputError
from gelnet.mechanics import HarmonicRepulsion, HarmonicSpring, Morse, SumPotential

from mechanics.mech_reference import morse_u


def _fd(pot, h, ai, aj, eps):
    U = lambda x: pot.derivatives(x, ai, aj)[0]  # noqa: E731
    d1 = (U(h + eps) - U(h - eps)) / (2 * eps)
    d2 = (U(h + eps) - 2 * U(h) + U(h - eps)) / eps**2
    return d1, d2


@pytest.mark.parametrize("kappa", [10.0, 60.0, 100.0, 200.0])
@pytest.mark.parametrize("radii", [(1.0, 1.0), (1.0, 3.0), (0.5, 5.0)])
def test_morse_derivatives_match_finite_differences(kappa, radii, rng):
    pot = Morse(D0=1.2, kappa=kappa, cutoff=1.0)
    ai, aj = radii
    h = rng.uniform(-0.5 / kappa, 5.0 / kappa, 20)
    U, dU, d2U = pot.derivatives(h, ai, aj)
    u0 = 1.2 * (ai + aj) / 2
    np.testing.assert_allclose(U, morse_u(h, u0, kappa), rtol=1e-13, atol=1e-13 * u0)
    eps = 1e-4 / kappa
    d1, d2 = _fd(pot, h, ai, aj, eps)
    scale1, scale2 = kappa * u0, kappa**2 * u0
    np.testing.assert_allclose(dU, d1, atol=1e-7 * scale1)
    np.testing.assert_allclose(d2U, d2, atol=1e-4 * scale2)


def test_morse_minimum_depth_and_weighting():
    pot = Morse(D0=1.0, kappa=60.0)
    U, dU, d2U = pot.derivatives(np.zeros(3), np.array([1.0, 1.0, 2.0]), np.array([1.0, 2.0, 2.0]))
    np.testing.assert_allclose(U, [-1.0, -1.5, -2.0])  # U0_SL = 1.5 U0_SS, U0_LL = 2 U0_SS
    np.testing.assert_allclose(dU, 0.0, atol=1e-12)
    np.testing.assert_allclose(d2U, 2 * 60.0**2 * np.array([1.0, 1.5, 2.0]))
    flat = Morse(D0=1.0, kappa=60.0, size_weighted=False)
    np.testing.assert_allclose(flat.derivatives(0.0, 1.0, 2.0)[0], -1.0)
    # inflection at ln 2 / kappa
    np.testing.assert_allclose(pot.derivatives(np.log(2) / 60.0, 1.0, 1.0)[2], 0.0, atol=1e-9)


def test_morse_cutoff_and_shift():
    pot = Morse(D0=1.0, kappa=60.0)
    assert pot.range == pytest.approx(3 / 60.0)
    U, dU, d2U = pot.derivatives(np.array([0.049, 0.051, 10.0]), 1.0, 1.0)
    assert U[0] != 0 and U[1] == 0 and dU[2] == 0 and d2U[1] == 0
    sh = Morse(D0=1.0, kappa=60.0, cutoff=0.1, shift=True)
    assert abs(sh.derivatives(0.1 - 1e-12, 1.0, 1.0)[0]) < 1e-9
    np.testing.assert_allclose(sh.derivatives(0.02, 1, 1)[1], Morse(D0=1.0, kappa=60.0, cutoff=0.1).derivatives(0.02, 1, 1)[1])
    with pytest.raises(InvalidInputError, match="'kappa' parameter of Morse"):
        Morse(kappa=-1)


def test_spring_repulsion_and_sum(rng):
    h = rng.uniform(-0.3, 0.3, 15)
    s = HarmonicSpring(k=3.0, rest=0.1)
    r = HarmonicRepulsion(k=50.0)
    tot = s + r
    assert isinstance(tot, SumPotential)
    U, dU, d2U = tot.derivatives(h, 1.0, 2.0)
    np.testing.assert_allclose(U, 1.5 * (h - 0.1) ** 2 + np.where(h < 0, 25.0 * h**2, 0.0))
    np.testing.assert_allclose(dU, 3.0 * (h - 0.1) + np.where(h < 0, 50.0 * h, 0.0))
    np.testing.assert_allclose(d2U, 3.0 + np.where(h < 0, 50.0, 0.0))
    assert HarmonicSpring(rest="contact").rest == 0.0
    with pytest.raises(InvalidInputError):
        HarmonicSpring(rest="touching")
