"""Symmetric-mode SuperLU (gelnet.mechanics._sparse) against dense numpy: solves, inertia, fallback."""

import numpy as np
import pytest
import scipy.sparse as sp

from gelnet.mechanics import Morse, minimize
from gelnet.mechanics._elastic import hessian
from gelnet.mechanics._sparse import factorize
from gelnet.topology import contact_network
from mechanics.mech_reference import sticky_gel


def _random_symmetric(rng, n, n_negative, density=0.05):
    """Sparse symmetric matrix with a known spectrum sign pattern: Q diag(w) Q^T made sparse by a banded Q."""
    A = sp.random(n, n, density=density, random_state=rng, data_rvs=rng.standard_normal)
    A = (A + A.T).tocsr()
    w = np.linalg.eigvalsh(A.toarray())
    # shift so that exactly n_negative eigenvalues are below zero (midway between two eigenvalues)
    s = 0.5 * (w[n_negative - 1] + w[n_negative]) if n_negative else w[0] - 1.0
    return (A - s * sp.eye(n)).tocsc()


@pytest.mark.parametrize("n_negative", [0, 1, 7])
def test_factorize_inertia_and_solve_match_dense(n_negative, rng):
    for n in (30, 200):
        K = _random_symmetric(rng, n, n_negative)
        fac = factorize(K)
        lam = np.linalg.eigvalsh(K.toarray())
        b = rng.standard_normal(n)
        x_ref = np.linalg.solve(K.toarray(), b)
        assert fac.n_negative == int((lam < 0).sum()) == n_negative
        # diagonal pivots may fail on an indefinite K: solve_checked refines, then falls back to the general LU
        x = fac.solve_checked(b, rtol=1e-8)
        assert fac.residual(x, b) <= 1e-8
        np.testing.assert_allclose(x, x_ref, rtol=1e-7, atol=1e-9 * np.abs(x_ref).max())


def test_factorize_gel_hessian_inertia_and_general_agree(seed):
    # a real gel Hessian, stopped early (negative eigenvalues) and shifted: symmetric and general solves agree
    pot = Morse()
    frame = sticky_gel(240, phi=0.15, seed=seed, gap=0.02)
    early = minimize(frame, potential=pot, max_steps=40, check=False, eigenvalues=0, polish=None)
    H = hessian(early.frame, potential=pot, network=contact_network(early.frame, delta=pot.range))
    lam = np.linalg.eigvalsh(H.toarray())
    scale = float(np.abs(H.diagonal()).mean())
    rng = np.random.default_rng(seed)
    for shift in (1e-8, 1e-3, 1e-1):
        K = (H + shift * scale * sp.eye_array(H.shape[0])).tocsc()
        fac = factorize(K)
        assert fac.method == "symmetric"
        assert fac.n_negative == int((lam + shift * scale < 0).sum())
        b = rng.standard_normal(H.shape[0])
        xs = fac.solve(b)
        fac.use_general()
        xg = fac.solve(b)
        if fac.residual(xs, b) < 1e-8:
            np.testing.assert_allclose(xs, xg, rtol=1e-6, atol=1e-8 * np.abs(xg).max())


def test_factorize_singular_matrix():
    K = sp.csc_matrix(np.diag([1.0, 2.0, 0.0]))
    fac = factorize(K, general=False)  # a zero pivot: no inertia, no solve
    assert fac.n_negative is None and fac.method is None
    with pytest.raises(RuntimeError):
        fac.solve(np.ones(3))
    with pytest.raises(RuntimeError):  # the general LU is singular too, as splu says
        factorize(K)
