"""Dimers, trimers and the FCC crystal: Hessian, Xi, Born terms against finite differences and lattice sums."""

import numpy as np
import pytest

import gelnet
from gelnet.mechanics import HarmonicSpring, Morse, affine_force_field, born_modulus, hessian, shear_modulus
from gelnet.topology import ContactNetwork

from mechanics.mech_reference import fcc_positions, fd_second_derivative, morse_model, sheared


def _small(rng, n, radii, box):
    """n particles near a box corner (bonds across faces), all pairs bonded, gaps in (-0.01, 0.9)."""
    while True:
        pos = [np.zeros(3)]
        for k in range(1, n):
            a = pos[int(rng.integers(k))]
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            pos.append(a + (radii[k] + radii[0] + rng.uniform(-0.005, 0.03)) * u)
        pos = np.array(pos) + box.cartesian([0.49, -0.49, 0.3])  # straddles periodic faces
        f = gelnet.Frame(box.wrap(pos), radii, box)
        ii, jj = np.triu_indices(n, 1)
        net = ContactNetwork.from_edges(ii, jj, frame=f)
        if net.h.min() > -0.01 and net.h.max() < 0.9:  # every pair inside the cutoff, no deep overlap
            return f, net


@pytest.mark.filterwarnings("ignore::gelnet.errors.ForceBalanceWarning")  # random frames, not minima, on purpose
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("kappa", [60.0, 100.0])
def test_hessian_and_xi_match_finite_differences(n, kappa, rng):
    box = gelnet.Box(12, 11, 13, xy=0.3, xz=-0.2, yz=0.1)
    radii = np.array([1.0, 3.0, 1.0])[:n]  # size ratio 1:3
    frame, net = _small(rng, n, radii, box)
    pot = Morse(D0=1.2, kappa=kappa, cutoff=1.0)
    model = morse_model(box, radii, net.i, net.j, kappa)
    x = frame.positions.ravel()
    # gradient of the independent model against its own energy
    np.testing.assert_allclose(model.gradient(x), model.numeric_gradient(x, eps=1e-7), atol=1e-5 * kappa)
    H = hessian(frame, potential=pot, network=net).toarray()
    Hn = model.numeric_hessian(x, eps=1e-7)
    np.testing.assert_allclose(H, Hn, atol=1e-6 * np.abs(Hn).max())
    # Xi: mixed derivative d/dgamma of the gradient under affine shear; central differences at eps and eps/2 combined
    # by Richardson extrapolation (the O(eps^2) truncation of a kappa a = 100 Morse pair near contact reached 2e-6 of
    # |Xi| for GELNET_TEST_SEED=6 with one difference at eps = 1e-6)
    def central(eps):
        bp, xp = sheared(box, x, eps)
        bm, xm = sheared(box, x, -eps)
        return ((model.gradient(xp, bp) - model.gradient(xm, bm)) / (2 * eps)).reshape(-1, 3)

    mixed = (4 * central(1e-6) - central(2e-6)) / 3
    xi_exact = affine_force_field(frame, potential=pot, network=net, force_term=True)
    np.testing.assert_allclose(xi_exact, mixed, atol=1e-6 * np.abs(mixed).max())
    # the paper's Xi differs by F_y e_x
    forces = -model.gradient(x).reshape(-1, 3)
    xi = affine_force_field(frame, potential=pot, network=net)
    np.testing.assert_allclose(xi[:, 0] - forces[:, 1], xi_exact[:, 0], atol=1e-9 * np.abs(mixed).max())
    # full affine modulus = (1/V) d^2E/dgamma^2 at affinely moved positions
    e_aff = lambda g: model.energy(sheared(box, x, g)[1], sheared(box, x, g)[0])  # noqa: E731
    h = 3e-5 * 60 / kappa
    d2 = fd_second_derivative(e_aff, h) / box.volume
    # the difference's own error estimate: the same stencil at 2h (truncation 16x, round-off 1/4 of h's)
    fd_err = abs(fd_second_derivative(e_aff, 2 * h) / box.volume - d2)
    ga_full = born_modulus(frame, potential=pot, network=net, full=True)
    # a second difference of the energy loses ~eps*|E|/h^2 to round-off (seen: 4e-5 relative for one seed), and
    # its truncation error is relative to the bonds' natural stiffness scale, not to G_A_full, which can cancel to
    # almost nothing for an unlucky orientation (GELNET_TEST_SEED=740506232: 3.45e-5 against a scale of ~30, FD off
    # by 6e-8); a sign error in the U'/r term would be off by far more
    x3 = frame.positions
    vec = box.minimum_image(x3[net.j] - x3[net.i])
    r = np.linalg.norm(vec, axis=1)
    _, dU, d2U = pot.derivatives(r - radii[net.i] - radii[net.j], radii[net.i], radii[net.j])
    natural = float(np.sum((np.abs(d2U) + np.abs(dU) / r) * r**2)) / box.volume
    # (a seed in session 7: 8.1e-8 off against 1e-8 natural = 7.4e-8): the bound also takes the FD's error estimate
    assert ga_full == pytest.approx(d2, rel=2e-4, abs=max(1e-8 * natural, 2 * fd_err))
    ga = born_modulus(frame, potential=pot, network=net)
    res = shear_modulus(frame.replace(positions=frame.positions), potential=pot, network=net, solver="dense")
    assert res.G_A == pytest.approx(ga, rel=1e-12)
    assert res.G_A_full == pytest.approx(ga_full, rel=1e-12)


def test_born_sign_is_minus_u_prime_over_r():
    """A stretched spring along (1,1,0): G_A V = (k - k h / r) r^2 / 4 (the paper's text, not + U'/r)."""
    r = 2.5
    d = r / np.sqrt(2)
    f = gelnet.Frame([[0, 0, 0], [d, d, 0]], 1.0, gelnet.Box.cube(20))
    k = 3.0
    ga = born_modulus(f, potential=HarmonicSpring(k=k), delta=1.0) * 20**3
    h = r - 2.0
    assert ga == pytest.approx((k - k * h / r) * r**2 / 4, rel=1e-12)


@pytest.mark.parametrize("kappa", [60.0, 200.0])
@pytest.mark.parametrize("tilt", [False, True])
def test_fcc_crystal_lattice_sum(kappa, tilt):
    """FCC at the Morse minimum, nearest-neighbour bonds: G_NA = 0 (inversion symmetry) and G_A by hand.

    Of the 12 directions <110>/sqrt2 only the 4 in the xy plane have n_x n_y != 0 (n_x^2 n_y^2 = 1/4),
    so sum over bonds of n_x^2 n_y^2 = N/2 and G_A = (N/2V) U''(0) r^2 with r = 2a, U''(0) = 2 kappa^2 D0.
    """
    a = 1.0
    a_lat = 2 * a * np.sqrt(2)
    pos, box = fcc_positions(4, a_lat)
    n = len(pos)
    frame = gelnet.Frame(pos, a, box)
    if tilt:  # the same crystal described in a sheared periodic cell (a lattice vector of the crystal)
        L = box.Lx
        m = box.matrix.copy()
        m[:, 1] += np.array([0.5 * L, 0, 0])  # a2 + a1/2 is a lattice translation (4 cells)
        sbox = gelnet.Box.from_matrix(m)
        frame = gelnet.Frame(sbox.wrap(pos), a, sbox)
    pot = Morse(D0=1.2, kappa=kappa)
    res = shear_modulus(frame, potential=pot, delta=0.1)
    assert len(res.per_bond) == 6 * n
    V = frame.box.volume
    expected = (n / 2) * (2 * kappa**2 * 1.2) * (2 * a) ** 2 / V
    assert res.G_A == pytest.approx(expected, rel=1e-12)
    assert abs(res.G_NA) < 1e-10 * res.G_A
    assert res.G == pytest.approx(expected, rel=1e-10)
    assert abs(res.sigma_yy) < 1e-10 * res.G_A
    assert res.diagnostics.max_force < 1e-9
    np.testing.assert_allclose(res.displacement, 0.0, atol=1e-10)
