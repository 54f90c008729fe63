import time

import numpy as np
import pytest
from scipy.spatial import cKDTree

import gelnet.sim as gs
from gelnet.sim import PlacementError


def _min_gap(pos, radii, L):
    tree = cKDTree(pos + L / 2, boxsize=L)
    pairs = tree.query_pairs(2 * radii.max() + 0.1, output_type="ndarray")
    d = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    d -= L * np.rint(d / L)
    return (np.linalg.norm(d, axis=1) - radii[pairs[:, 0]] - radii[pairs[:, 1]]).min()


def test_bimodal_phi_02_without_overlaps_in_seconds(seed):
    sy = gs.System(L=42.0)
    radii = np.r_[np.full(sy.n_small, 1.0), np.full(sy.n_large, 2.0)]
    gs.random_placement(20.0, radii[:20], seed=seed)  # compile outside the timing
    t0 = time.perf_counter()
    pos = gs.random_placement(sy.L, radii, min_gap=0.002, seed=seed)
    assert time.perf_counter() - t0 < 5.0
    assert pos.shape == (len(radii), 3)
    assert np.all(np.abs(pos) <= sy.L / 2)
    assert _min_gap(pos, radii, sy.L) >= 0.002
    phi = np.sum(4 / 3 * np.pi * radii**3) / sy.L**3
    assert phi == pytest.approx(0.2, abs=2e-3)


def test_numba_matches_python_reference(seed):
    rng = np.random.default_rng(seed)
    radii = np.where(rng.random(150) < 0.8, 1.0, 2.0)
    a = gs.random_placement(20.0, radii, min_gap=0.01, seed=seed, method="numba")
    b = gs.random_placement(20.0, radii, min_gap=0.01, seed=seed, method="python")
    np.testing.assert_array_equal(a, b)
    assert _min_gap(a, radii, 20.0) >= 0.01


def test_seeded_and_fails_cleanly():
    radii = np.full(100, 1.0)
    np.testing.assert_array_equal(gs.random_placement(14.0, radii, seed=5), gs.random_placement(14.0, radii, seed=5))
    with pytest.raises(PlacementError, match="lower phi"):
        gs.random_placement(6.0, np.full(60, 1.0), seed=1, max_attempts=200)
