"""shear_modulus: relaxed modulus against finite-difference shear, zero modes, solvers, invariances, classes."""

import warnings

import networkx as nx
import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.errors import EmptyNetworkError
from gelnet.mechanics import HarmonicSpring, Morse, minimize, shear_modulus
from gelnet.topology import ContactNetwork, contact_network

from mechanics.mech_reference import (
    fcc_positions,
    morse_model,
    newton_relax,
    relaxed_modulus,
    spring_model,
)


def _spring_network(rng, n=90, ratio=3.0):
    """Random bimodal (1:ratio) points in a tilted periodic box, bonds within gap 0.15, springs at rest at contact,
    relaxed at fixed bonds: an over-constrained, prestressed mechanical equilibrium."""
    box = gelnet.Box(4.6, 4.8, 4.5, xy=0.2, xz=-0.1, yz=0.05)
    radii = np.where(rng.random(n) < 0.5, 0.3, 0.3 * ratio)
    frame = gelnet.Frame(box.cartesian(rng.random((n, 3)) - 0.5), radii, box)
    while True:  # drop particles with < 4 bonds (local floppy modes), until none is left
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # deep overlaps are fine for springs
            net = contact_network(frame, delta=0.15)
        keep = net.degree >= 4
        if keep.all():
            break
        frame = frame.select(keep)
        radii = frame.radii
    model = spring_model(box, radii, net.i, net.j)
    # to 1e-10 with gelnet, so that the reference Newton below only polishes (from 1e-5 it stalled once at |g| 6e-6,
    # GELNET_TEST_SEED=1497649873)
    x = minimize(frame, potential=HarmonicSpring(k=1.0), network=net, fmax=1e-10, eigenvalues=0).frame.positions
    x = newton_relax(model, x.ravel())
    return frame.replace(positions=x.reshape(-1, 3)), net, model


def _morse_crystal(rng, kappa, cells=2):
    """FCC with 4 % polydisperse radii and jittered sites, nearest-neighbour Morse bonds, relaxed: disordered,
    prestressed, rigid."""
    pos, box = fcc_positions(cells, 2 * np.sqrt(2))
    n = len(pos)
    radii = 1.0 + (60.0 / kappa) * rng.uniform(-0.02, 0.02, n)
    pos = box.wrap(pos + (60.0 / kappa) * rng.normal(scale=0.01, size=pos.shape))
    frame = gelnet.Frame(pos, radii, box)
    net = contact_network(frame, delta=0.3)
    pot = Morse(D0=1.2, kappa=kappa, cutoff=2.0)
    model = morse_model(box, radii, net.i, net.j, kappa)
    x = minimize(frame, potential=pot, network=net, fmax=1e-7, eigenvalues=0).frame.positions
    x = newton_relax(model, x.ravel(), gtol=1e-10 * kappa)
    return frame.replace(positions=x.reshape(-1, 3)), net, model, pot


def test_spring_network_matches_finite_difference_shear(rng):
    """(1/V) d^2E/dgamma^2 of the relaxed network (bonds fixed) = G_A_full - G_NA = G_full, to 1e-4.

    The network is prestressed, so the paper's G = G_A - G_NA differs from it by sigma_yy. As in the stiff-Morse test
    below, G_full is checked on every draw against the linear response computed numerically from the independent
    model, and against the relaxed finite difference on a draw where that is step-independent: a draw near a
    soft-mode bifurcation (GELNET_TEST_SEED=1220961395: gelnet 0.0817596, numerical linear response 0.0817600, finite
    differences 0.08215 / 0.08178 at eps = 1e-4 / 5e-5) is replaced by the next one."""
    for _ in range(8):
        frame, net, model = _spring_network(rng)
        res = shear_modulus(frame, potential=HarmonicSpring(k=1.0), network=net)
        x = frame.positions.ravel()
        # the numerical linear response of these soft (k = 1), nearly floppy networks is only good to ~1e-4
        # (finite-difference Hessian through a pseudo-inverse; 7e-5 apart at GELNET_TEST_SEED=363106758): a sanity
        # check on every draw, the relaxed finite difference below is the 1e-4 oracle
        assert res.G_full == pytest.approx(_linear_response_modulus(model, x), rel=1e-3)
        # the check means something when the non-affine and the stress terms both matter at the 1e-4 tolerance;
        # a draw where they do not (e.g. |sigma_yy| = 8e-4 G_A at GELNET_TEST_SEED=60444754) is replaced
        if not (res.G_NA > 0.1 * res.G_A and abs(res.sigma_yy) > 1e-3 * res.G_A):
            continue
        try:
            fd, fd_half = relaxed_modulus(model, x, eps=1e-4), relaxed_modulus(model, x, eps=5e-5)
        except (AssertionError, FloatingPointError):  # a relaxation stalled (GELNET_TEST_SEED=1358426505): a bifurcation
            continue
        if abs(fd - fd_half) <= 1e-5 * abs(fd):
            break
    else:
        pytest.fail("eight draws in a row without a significant non-affine and stress term and a smooth relaxed energy")
    assert res.G_full == pytest.approx(fd, rel=1e-4)
    assert res.G_full == pytest.approx(res.G + res.sigma_yy, rel=1e-12)
    assert res.diagnostics.residual < 1e-8


def _linear_response_modulus(model, x, eps=1e-5):
    """(1/V)(d^2E/dgamma^2 at fixed fractional positions - Xi . H^+ Xi) from the independent model alone:
    the affine term and Xi = d grad / d gamma by central differences, H numerically, a dense pseudo-inverse."""
    from mechanics.mech_reference import fd_first_derivative, fd_second_derivative, sheared

    def at(g):
        box, y = sheared(model.box, x, g)
        return box, y

    affine = fd_second_derivative(lambda g: model.energy(at(g)[1], at(g)[0]), eps)
    xi = np.array([fd_first_derivative(lambda g: model.gradient(at(g)[1], at(g)[0])[k], eps) for k in range(len(x))])
    u = np.linalg.pinv(model.numeric_hessian(x), rcond=1e-10, hermitian=True) @ xi
    return (affine - xi @ u) / model.box.volume


@pytest.mark.parametrize("kappa", [60.0, 100.0, 200.0])
def test_stiff_morse_network_matches_finite_difference_shear(kappa, rng):
    """G_full against (a) the linear response computed numerically from the independent model, and (b) the
    relaxed-energy finite difference d^2E/dgamma^2 / V at two strain steps.

    (b) needs the sheared states to relax smoothly: a rare draw (seen at kappa = 60, GELNET_TEST_SEED=1035484270) sits near a
    bifurcation of a soft mode, where relaxations at strain 1e-4 land on different branches and the finite
    difference changes with the step (measured: 4653 / 8669 / 10165 at eps = 1e-4 / 2e-4 / 5e-4 while the linear
    response, by (a) and by gelnet, is 10328.0154). Such draws are detected by the step test and replaced by
    the next draw of the same generator (up to 8: at kappa = 200 three bad draws in a row were seen,
    GELNET_TEST_SEED=195993210, step dependence 2e-3 / 8e-5 / 7e-3); (a) is checked on every draw."""
    for _ in range(8):
        frame, net, model, pot = _morse_crystal(rng, kappa)
        res = shear_modulus(frame, potential=pot, network=net)
        assert np.isfinite(res.G) and res.G_NA > 0
        x = frame.positions.ravel()
        # the numerical linear response (finite-difference Hessian and Xi) is good to ~1e-6 at kappa = 200
        # (GELNET_TEST_SEED=1361994094: 1.03e-6 apart)
        assert res.G_full == pytest.approx(_linear_response_modulus(model, x), rel=5e-6)
        eps = 2e-4 * 60 / kappa
        try:
            fd, fd_half = relaxed_modulus(model, x, eps=eps), relaxed_modulus(model, x, eps=eps / 2)
        except (AssertionError, FloatingPointError):  # a relaxation stalled or blew up: the draw is at a bifurcation
            continue
        if abs(fd - fd_half) <= 1e-5 * abs(fd):
            break
    else:
        pytest.fail("eight draws in a row had no smooth relaxed energy under shear")
    assert res.G_full == pytest.approx(fd, rel=1e-4)


def _add_floppy_parts(frame, net, rng):
    """Add an isolated particle, a dangling 3-chain and a two-bond (V) particle, all bonds at rest (h = 0)."""
    pos = [p for p in frame.positions]
    radii = list(frame.radii)
    n0 = len(pos)
    edges = [(int(a), int(b)) for a, b in zip(net.i, net.j)]
    pos.append(frame.box.cartesian([0.1, 0.2, 0.3]))  # isolated
    radii.append(0.3)
    prev = 0
    for _ in range(3):  # dangling chain on particle 0
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        pos.append(pos[prev] + (radii[prev] + 0.3) * u)
        radii.append(0.3)
        edges.append((prev, len(pos) - 1))
        prev = len(pos) - 1
    # a V particle bonded to both ends of core bond 0, at rest length from each
    a, b = edges[0]
    ca, cb = pos[a], pos[a] + frame.box.minimum_image(pos[b] - pos[a])
    ra, rb = radii[a] + 0.3, radii[b] + 0.3
    d = cb - ca
    D = np.linalg.norm(d)
    e = d / D
    t = (ra * ra - rb * rb + D * D) / (2 * D)
    w = np.cross(e, rng.normal(size=3))
    w /= np.linalg.norm(w)
    pos.append(ca + t * e + np.sqrt(max(ra * ra - t * t, 0.0)) * w)
    radii.append(0.3)
    edges += [(a, len(pos) - 1), (b, len(pos) - 1)]
    big = gelnet.Frame(frame.box.wrap(np.array(pos)), np.array(radii), frame.box)
    i, j = np.array(edges).T
    return big, ContactNetwork.from_edges(i, j, frame=big), n0


def test_rattlers_and_floppy_parts_equal_removal_by_hand(rng):
    frame, net, _ = _spring_network(rng, n=90)
    pot = HarmonicSpring(k=1.0)
    core = shear_modulus(frame, potential=pot, network=net)
    big, bnet, n0 = _add_floppy_parts(frame, net, rng)
    for solver in ("direct", "dense", "minres", "cg"):
        res = shear_modulus(big, potential=pot, network=bnet, solver=solver)
        assert res.G_full == pytest.approx(core.G_full, rel=1e-7), solver
        assert res.G == pytest.approx(core.G, rel=1e-7), solver
        # the extra bonds keep their own G_A and G_NA, which cancel
        extra = res.per_bond[(res.per_bond.i >= n0) | (res.per_bond.j >= n0)]
        assert len(extra) == 5
        np.testing.assert_allclose(extra.G_A, extra.G_NA, rtol=1e-6, atol=1e-9 * core.G_A)
        assert np.all(np.isfinite(res.displacement))
    d = res.diagnostics
    assert d.n_isolated >= 1 and d.n_dangling >= 3


def test_solvers_agree_and_report_residuals(rng):
    frame, net, _ = _spring_network(rng, n=90)
    pot = HarmonicSpring(k=1.0)
    ref = shear_modulus(frame, potential=pot, network=net, solver="dense")
    for solver in ("direct", "minres", "cg"):
        res = shear_modulus(frame, potential=pot, network=net, solver=solver, tol=1e-10)
        assert res.G_NA == pytest.approx(ref.G_NA, rel=1e-7), solver
        assert res.diagnostics.residual < 1e-7
        np.testing.assert_allclose(res.per_bond.G_NA, ref.per_bond.G_NA, atol=1e-6 * abs(ref.per_bond.G_NA).max())
    assert ref.diagnostics.n_zero_modes >= 3


def test_per_bond_split_sums_translation_and_relabelling(rng):
    frame, net, _ = _spring_network(rng, n=90)
    pot = HarmonicSpring(k=1.0)
    res = shear_modulus(frame, potential=pot, network=net)
    pb = res.per_bond
    assert pb.G_A.sum() == pytest.approx(res.G_A, rel=1e-12)
    assert pb.G_NA.sum() == pytest.approx(res.G_NA, rel=1e-12)
    assert res.G_NA == pytest.approx(float(np.sum(res.xi * res.displacement)) / res.volume, rel=1e-10)
    # translation (wrapping across faces)
    moved = frame.replace(positions=frame.box.wrap(frame.positions + rng.normal(size=3) * 3))
    r2 = shear_modulus(moved, potential=pot, network=net)
    assert r2.G_NA == pytest.approx(res.G_NA, rel=1e-9) and r2.G_A == pytest.approx(res.G_A, rel=1e-12)
    # relabelling
    perm = rng.permutation(frame.n_particles)
    inv = np.argsort(perm)
    pframe = frame.replace(positions=frame.positions[perm], radii=frame.radii[perm])
    pnet = ContactNetwork.from_edges(inv[net.i], inv[net.j], frame=pframe)
    r3 = shear_modulus(pframe, potential=pot, network=pnet)
    assert r3.G_NA == pytest.approx(res.G_NA, rel=1e-9)
    key = lambda a, b: np.minimum(a, b) * 10**6 + np.maximum(a, b)  # noqa: E731
    orig = dict(zip(key(pb.i.to_numpy(), pb.j.to_numpy()), pb.G_NA))
    mapped = key(perm[r3.per_bond.i.to_numpy()], perm[r3.per_bond.j.to_numpy()])
    np.testing.assert_allclose(r3.per_bond.G_NA, [orig[k] for k in mapped], rtol=1e-6, atol=1e-9 * res.G_A)


def test_by_class_with_tetrahedra_from_networkx(rng):
    frame, net, _ = _spring_network(rng, n=90)
    res = shear_modulus(frame, potential=HarmonicSpring(k=1.0), network=net)
    g = net.to_networkx()
    tet = np.zeros(net.n_bonds, bool)
    for clique in nx.enumerate_all_cliques(g):
        if len(clique) == 4:
            for a in clique:
                for b in clique:
                    if a < b:
                        tet[net.bond_id(a, b)] = True
    assert tet.any()
    bridge = np.where(rng.random(net.n_bonds) < 0.1, "SB", np.where(rng.random(net.n_bonds) < 0.1, "MB", "none"))
    table = pd.DataFrame({"i": net.j, "j": net.i, "in_tetrahedron": tet, "high_ebc": rng.random(net.n_bonds) < 0.1,
                          "bridge": bridge}).sample(frac=1.0, random_state=1)  # shuffled, reversed i/j
    out = shear_modulus(frame, potential=HarmonicSpring(k=1.0), network=net, classes=table).classes.set_index("class")
    ga, gna = res.per_bond.G_A.to_numpy(), res.per_bond.G_NA.to_numpy()
    assert out.loc["tetrahedra", "G_A_sum"] == pytest.approx(ga[tet].sum())
    assert out.loc["SB", "G_NA_mean"] == pytest.approx(gna[bridge == "SB"].mean())
    other = ~(tet | (bridge != "none") | table.sort_index()["high_ebc"].to_numpy())
    assert out.loc["other", "n_bonds"] == other.sum()
    assert out.loc["tetrahedra", "G_A_rel"] == pytest.approx(1.0)
    assert out.loc["MB", "G_A_rel"] == pytest.approx(ga[bridge == "MB"].mean() / ga[tet].mean())
    sums = res.by_class({"tet": tet}, normalize="tet", statistic="sum").set_index("class")
    assert sums.loc["other", "G_A_rel"] == pytest.approx(ga[~tet].sum() / ga[tet].sum())


def test_single_bond_no_bonds_and_float32():
    box = gelnet.Box.cube(10)
    d = 2.0 / np.sqrt(2)
    f = gelnet.Frame(np.array([[0, 0, 0], [d, d, 0]], dtype=np.float32), np.float32(1.0) * np.ones(2, np.float32), box)
    assert f.positions.dtype == np.float64
    pot = Morse()
    res = shear_modulus(f, potential=pot, delta=0.01)
    # one bond: a leaf, condensed exactly: G_NA V = c^2 / U'' with c = (U'' - U'/r) r n_x n_y
    v = f.positions[1] - f.positions[0]
    r = np.linalg.norm(v)
    _, dU, d2U = pot.derivatives(r - 2.0, 1.0, 1.0)
    c = (d2U - dU / r) * r * v[0] * v[1] / r**2
    assert res.G_NA == pytest.approx(c * c / d2U / box.volume, rel=1e-10)
    assert res.G_A == pytest.approx((d2U - dU / r) * r**2 * (v[0] * v[1] / r**2) ** 2 / box.volume, rel=1e-12)
    with pytest.raises(EmptyNetworkError):
        shear_modulus(gelnet.Frame([[0, 0, 0], [5, 0, 0]], 1.0, box), potential=Morse())


def test_morse_gel_from_minimize_is_consistent(rng):
    """A FIRE-quenched Morse crystal with free bonds: default bonds (pairs within 3/kappa) are in force balance."""
    pos, box = fcc_positions(2, 2 * np.sqrt(2) * 1.003)
    frame = gelnet.Frame(box.wrap(pos + rng.normal(scale=0.002, size=pos.shape)), 1.0, box)
    pot = Morse()
    out = minimize(frame, potential=pot, fmax=1e-9)
    assert out.converged and out.n_negative == 0
    res = shear_modulus(out.frame, potential=pot)
    assert res.diagnostics.max_force < 1e-8
    assert len(res.per_bond) == 6 * len(pos)
    assert res.G > 0 and abs(res.G_NA) < 1e-6 * res.G_A


def test_open_box_volume_is_said_or_given(rng):
    """Confocal data (open box): the moduli are per volume, and the open box is only the centres' bounding region."""
    from gelnet.errors import GelnetWarning, InvalidInputError

    a = 2.0 * np.sqrt(2.0)  # touching FCC: every nearest-neighbour spring at its rest length (no force)
    cells = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 1, 3)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    pos = ((cells + basis) * a).reshape(-1, 3) + rng.normal(size=3)
    frame = gelnet.Frame(pos, 1.0, gelnet.Box.bounding(pos))
    pot = HarmonicSpring(k=1.0, cutoff=0.1)
    with pytest.warns(GelnetWarning, match=r"open along x, y, z: the moduli are per V = .*Pass volume="):
        a = shear_modulus(frame, potential=pot)
    assert a.volume == pytest.approx(frame.box.volume)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GelnetWarning)
        b = shear_modulus(frame, potential=pot, volume=1000.0)
    # per volume: G V is the same sum over bonds whatever V is
    assert b.volume == 1000.0
    assert b.G_A * 1000.0 == pytest.approx(a.G_A * frame.box.volume, rel=1e-12)
    assert b.G_NA * 1000.0 == pytest.approx(a.G_NA * frame.box.volume, rel=1e-9)
    # one flat layer: the open box is thinner than a particle, its volume is no sample's
    layer = pos[np.isclose(pos[:, 2], pos[:, 2].min())]
    flat = gelnet.Frame(layer, 1.0, gelnet.Box.bounding(layer))
    with pytest.raises(InvalidInputError, match=r"open along x, y, z and only .* wide along z.*Pass volume="):
        shear_modulus(flat, potential=pot)
    assert shear_modulus(flat, potential=pot, volume=100.0).volume == 100.0
    with pytest.raises(InvalidInputError, match="'volume' parameter"):
        shear_modulus(frame, potential=pot, volume=-1.0)
