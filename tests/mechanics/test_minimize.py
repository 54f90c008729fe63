"""FIRE minimisation: numba force loop against its numpy reference, convergence, errors, Hessian report."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import InvalidInputError, NotConvergedError
from gelnet.lib import numba_threads
from gelnet.mechanics import HarmonicRepulsion, HarmonicSpring, Morse, minimize
from gelnet.mechanics._fire_kernels import (
    fire_chunk,
    forces_parallel,
    pair_forces_numba,
    pair_forces_numpy,
    pair_forces_parallel,
    parallel_layout,
)
from gelnet.lib.neighbours import gap_pairs as _pairs
from gelnet.topology import contact_network

from mechanics.mech_reference import morse_model, sticky_gel


@pytest.mark.parametrize("kernel", ["serial", "parallel"])
def test_numba_force_loop_matches_numpy(any_box, rng, kernel):
    n = 150
    pos = any_box.cartesian(rng.random((n, 3)) - 0.5)
    radii = np.where(rng.random(n) < 0.5, 0.5, 1.0)
    i, j = np.triu_indices(n, 1)
    keep = rng.random(len(i)) < 0.05
    i, j = i[keep], j[keep]
    pot = Morse(kappa=2.0, cutoff=3.0) + HarmonicRepulsion(k=5.0) + HarmonicSpring(k=0.1, rest=0.2, cutoff=1.0)
    terms = np.array(pot._terms(), dtype=float)
    args = (pos, i, j, radii, any_box.matrix, any_box.inverse, np.array(any_box.periodic), terms)
    if kernel == "parallel":  # any pair order: the layout sorts by finder
        o = rng.permutation(len(i))
        args = (pos, i[o], j[o]) + args[3:]
    with np.errstate(over="ignore"):
        f1, e1 = (pair_forces_numba if kernel == "serial" else pair_forces_parallel)(*args)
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


def _with_threads(k, fn):
    with numba_threads(k):
        return fn()


def test_parallel_kernels_independent_of_thread_count(seed):
    # forces and a FIRE chunk with the parallel kernel: the same bits on 1 and on all threads
    frame = sticky_gel(700, phi=0.15, seed=seed, gap=0.005)  # > 2 blocks of finders
    pot = Morse()
    terms = np.array(pot._terms(), dtype=float)
    box, radii = frame.box, frame.radii
    x0 = frame.positions.copy()
    i, j = _pairs(x0, box, radii, 3 * pot.range)
    layout = parallel_layout(i, j, len(x0))
    geo = (radii, box.matrix, box.inverse, np.array(box.periodic), terms)
    dt = 0.25 / np.sqrt(2 * 60.0**2 * 1.2 * 2)
    params = np.array([dt, dt * 1e-3, 5, 1.1, 0.5, 0.25, 0.99, 0.025])

    def run():
        out = np.empty_like(x0)
        e = forces_parallel(x0, layout[1], *layout[2:5], *geo, out, *layout[5:])
        x, v, f = x0.copy(), np.zeros_like(x0), np.zeros_like(x0)
        state = np.array([dt / 10, 0.25, 0.0, 0.0])
        res = fire_chunk(x, v, f, state, layout[0], layout[1], *geo, x0.copy(), np.inf, 0.0, 300, params, *layout[2:])
        return out, e, x, res

    one = _with_threads(1, run)
    many = _with_threads(8, run)
    np.testing.assert_array_equal(one[0], many[0])
    assert one[1] == many[1]
    np.testing.assert_array_equal(one[2], many[2])
    assert one[3] == many[3]
    # and the same forces as the numpy reference
    ref, e_ref = pair_forces_numpy(x0, i, j, *geo)
    np.testing.assert_allclose(one[0], ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    assert one[1] == pytest.approx(e_ref, rel=1e-12)


def test_threads_option_gives_the_same_minimum(seed):
    frame = sticky_gel(80, phi=0.15, seed=seed, gap=0.005)
    kw = dict(potential=Morse(), fmax=1e-9, eigenvalues=0)
    a = minimize(frame, threads=1, **kw)
    b = minimize(frame, threads=2, **kw)
    assert a.converged and b.converged
    assert b.energy == pytest.approx(a.energy, rel=1e-10)
    assert a.fire_seconds > 0 and a.newton_seconds > 0 and a.seconds >= a.fire_seconds + a.newton_seconds
    with pytest.raises(InvalidInputError, match="threads"):
        minimize(frame, threads=0, **kw)


def test_inertia_count_matches_dense_spectrum(seed):
    # a gel stopped early (saddles, negative eigenvalues) and its minimum: count_below = dense count
    from gelnet.mechanics._elastic import hessian
    from gelnet.mechanics._minimize import count_below

    pot = Morse()
    frame = sticky_gel(240, phi=0.15, seed=seed, gap=0.02)  # > 600 dofs
    early = minimize(frame, potential=pot, max_steps=40, check=False, eigenvalues=0, polish=None)
    done = minimize(frame, potential=pot, fmax=1e-8)
    assert done.is_minimum
    for f in (early.frame, done.frame):
        net = contact_network(f, delta=pot.range)
        H = hessian(f, potential=pot, network=net)
        lam = np.linalg.eigvalsh(H.toarray())
        scale = float(np.abs(H.diagonal()).mean())
        for thr in (-1e-8 * scale, -1e-3 * scale, -1e-1 * scale):
            assert count_below(H, thr) == int((lam < thr).sum())


@pytest.mark.parametrize("kappa", [100.0, 200.0])
def test_fixed_network_stiff_overlapping_start_converges(kappa, seed):
    # jittered FCC with overlaps up to ~5/kappa: at the old fixed-network max_move (0.1 radius) FIRE blew the
    # crystal apart (r -> 0, ZeroDivisionError) for GELNET_TEST_SEED=321930063; the Morse cap 1.5/kappa keeps it
    from mechanics.mech_reference import fcc_positions

    for s in (seed, 321930063 + 7919):
        rng = np.random.default_rng(s)
        pos, box = fcc_positions(2, 2 * np.sqrt(2))
        radii = 1.0 + (60.0 / kappa) * rng.uniform(-0.02, 0.02, len(pos))
        pos = box.wrap(pos + (60.0 / kappa) * rng.normal(scale=0.01, size=pos.shape))
        frame = gelnet.Frame(pos, radii, box)
        net = contact_network(frame, delta=0.3)
        pot = Morse(D0=1.2, kappa=kappa, cutoff=2.0)
        res = minimize(frame, potential=pot, network=net, fmax=1e-7, eigenvalues=6)
        model = morse_model(box, radii, net.i, net.j, kappa)
        g = model.gradient(res.frame.positions.ravel()).reshape(-1, 3)
        assert res.converged and np.sqrt((g**2).sum(axis=1)).max() < 1e-6
        assert res.is_minimum


def test_progress_bar_reports_and_changes_nothing(capsys):
    frame = sticky_gel(120, phi=0.15, seed=3, gap=0.02)
    a = minimize(frame, potential=Morse(), eigenvalues=0)
    b = minimize(frame, potential=Morse(), eigenvalues=0, progress=True)
    err = capsys.readouterr().err
    assert "minimize" in err and "max|F|" in err and f"{b.n_steps + b.n_newton}step" in err  # tqdm shows the last state
    assert (a.n_steps, a.n_newton, a.energy, a.max_force) == (b.n_steps, b.n_newton, b.energy, b.max_force)
    np.testing.assert_array_equal(a.frame.positions, b.frame.positions)


def test_coincident_particles_are_refused_not_divided_by():
    from gelnet.errors import InvalidInputError

    f = gelnet.Frame([[0, 0, 0], [0, 0, 0], [5, 5, 5]], 1.0, gelnet.Box(10, 10, 10))
    with pytest.raises(InvalidInputError, match=r"particles 0 and 1 sit at the same position"):
        minimize(f, potential=Morse())
