"""FireMinimizer: the FIRE stage of minimize as an object (state, step / run(n), converged)."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import InvalidInputError
from gelnet.mechanics import FireMinimizer, HarmonicSpring, Morse, minimize

from mechanics.mech_reference import sticky_gel


def test_run_matches_minimize_fire_alone(seed):
    frame = sticky_gel(80, phi=0.15, seed=seed, gap=0.005)
    ref = minimize(frame, potential=Morse(), fmax=1e-9, polish=None, eigenvalues=0)
    m = FireMinimizer(frame, potential=Morse(), fmax=1e-9)
    m.unjam()
    assert m.run() and m.converged
    assert (m.n_steps, m.n_rebuilds, m.energy, m.max_force) == (ref.n_steps, ref.n_rebuilds, ref.energy, ref.max_force)
    np.testing.assert_array_equal(m.to_frame().positions, ref.frame.positions)


@pytest.mark.parametrize("method", ["numba", "numpy"])
def test_runs_in_pieces_continue_the_state(method, seed):
    frame = sticky_gel(60, phi=0.15, seed=seed, gap=0.005)
    net = gelnet.topology.contact_network(frame, delta=Morse().range)

    def pieces(network):
        whole = FireMinimizer(frame, potential=Morse(), network=network, method=method)
        whole.run(40)
        parts = FireMinimizer(frame, potential=Morse(), network=network, method=method)
        parts.run(15)
        parts.run(20)
        for _ in range(5):
            parts.step()
        assert whole.n_steps == parts.n_steps == 40
        return whole, parts

    # fixed bonds: the state carries over exactly
    whole, parts = pieces(net)
    np.testing.assert_array_equal(whole.x, parts.x)
    np.testing.assert_array_equal(whole.v, parts.v)
    assert (whole.dt, whole.alpha, whole.n_pos, whole.energy) == (parts.dt, parts.alpha, parts.n_pos, parts.energy)
    # free bonds: each run starts on a fresh pair list (its own summation order), so to round-off
    whole, parts = pieces(None)
    np.testing.assert_allclose(whole.x, parts.x, rtol=0, atol=1e-12)
    assert (whole.dt, whole.alpha, whole.n_pos) == (parts.dt, parts.alpha, parts.n_pos)
    assert whole.energy == pytest.approx(parts.energy, rel=1e-12)


def test_state_budget_restart_and_fixed_bonds():
    f = gelnet.Frame([[0, 0, 0], [2.03, 0, 0], [0, 2.05, 0]], 1.0, gelnet.Box.cube(10))
    m = FireMinimizer(f, potential=Morse(), max_steps=3)
    assert not m.converged and np.isinf(m.max_force)  # nothing evaluated yet
    assert not m.run() and m.n_steps == 3  # the budget is over the minimiser's life
    assert not m.run(10) and m.n_steps == 3
    assert m.dt > 0 and m.alpha > 0
    m.restart()
    assert m.dt == pytest.approx(m.dt_max / 10) and m.alpha == 0.25 and m.n_pos == 0 and not m.v.any()
    net = gelnet.topology.contact_network(f, delta=0.1)
    s = FireMinimizer(f, potential=HarmonicSpring(k=1.0), network=net, fmax=1e-10)
    assert s.pairs is not None and s.run() and s.n_rebuilds == 0
    np.testing.assert_allclose(gelnet.topology.contact_network(s.to_frame(), delta=0.1).h, 0.0, atol=1e-9)


def test_validation_names_the_class():
    f = gelnet.Frame([[0, 0, 0], [2.03, 0, 0]], 1.0, gelnet.Box.cube(10))
    with pytest.raises(InvalidInputError, match="'fmax' parameter of FireMinimizer"):
        FireMinimizer(f, potential=Morse(), fmax=-1.0)
    with pytest.raises(InvalidInputError, match="FireMinimizer with free bonds needs a potential with a finite range"):
        FireMinimizer(f, potential=HarmonicSpring(k=1.0))
    with pytest.raises(InvalidInputError, match="'fmax' parameter of minimize"):
        minimize(f, potential=Morse(), fmax=-1.0)
