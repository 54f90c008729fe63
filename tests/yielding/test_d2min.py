"""D2min: zero under affine maps (across tilt flips), an analytic single-displacement value, numpy vs loop."""

import warnings

import numpy as np
import pytest

import gelnet
from gelnet.errors import BoxTooSmallError, InvalidInputError
from gelnet.yielding import d2min, d2min_series
from helpers import BOXES, random_frame


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


@pytest.mark.parametrize("gamma", [0.3, 2.7, -4.35])
def test_zero_for_affine_shear_across_tilt_flips(any_box, gamma, rng, shear_tools):
    ref = random_frame(any_box, rng, n=300)
    frames, _ = shear_tools["sheared_frames"](ref, [0.0, gamma])
    cur = shear_tools["shuffled"](frames[1], rng)
    for method in ("numba", "numpy", "loop") if gamma == 2.7 else ("numba", "numpy"):
        res = d2min(ref, cur, cutoff=3.0, method=method)
        assert res.valid.sum() > 250
        assert np.nanmax(res.values) < 1e-18 * 3.0**2 * 30
        assert np.all(np.isnan(res.values) == ~res.valid)


def test_zero_for_general_affine_map(rng):
    """A general deformation (rotation and stretch) of an open system, and a uniform translation."""
    box = gelnet.Box(16, 16, 16, periodic=(False, False, False))
    ref = random_frame(box, rng, n=300)
    A = _rotation(rng) @ (np.eye(3) + 0.2 * rng.normal(size=(3, 3)))
    cur = ref.replace(positions=ref.positions @ A.T + rng.normal(size=3) * 5)
    res = d2min(ref, cur, cutoff=3.0)
    assert np.nanmax(res.values) < 1e-16


def test_analytic_single_displaced_neighbour(rng):
    r"""Particle 0 with a symmetric shell of six neighbours at +-a along three orthogonal axes.

    X = sum d0 d0^T = 2 a^2 I. Neighbour 1 (at +a e1) moves by u: Y = X + u (a e1)^T, so
    J = Y X^{-1} = I + u e1^T / (2a). Residuals d_j - J d0_j: u/2 for the moved neighbour and
    u/2 for its opposite (-a e1), 0 for the four others, so D2min = |u|^2 / 2. After a further
    affine map A of everything, every separation is multiplied by A: D2min = |A u|^2 / 2.
    """
    a = 1.3
    Q = _rotation(rng)
    axes = Q.T  # rows: three orthonormal directions
    shell = np.array([s * a * axes[k] for k in range(3) for s in (1, -1)])
    centre = rng.uniform(-3, 3, size=3)
    pos = np.vstack([centre, centre + shell])
    box = gelnet.Box(20, 20, 20, xy=0.3)
    ref = gelnet.Frame(box.wrap(pos), 0.5, box)
    u = rng.normal(0, 0.2, size=3)
    moved = pos.copy()
    moved[1] += u
    A = np.eye(3)
    A[0, 1] = 1.7  # shear by 1.7: the tilt flips
    new = moved @ A.T
    cur_box = box.sheared(box.xy + 1.7 - np.rint(box.xy + 1.7))
    cur = gelnet.Frame(cur_box.wrap(new), 0.5, cur_box, strain=1.7)
    for method in ("numba", "numpy", "loop"):
        res = d2min(ref, cur, cutoff=1.2 * a, method=method)
        assert res.valid[0] and not res.valid[1:].any()  # the shell particles have one neighbour each
        assert res.n_neighbors[0] == 6
        np.testing.assert_allclose(res.values[0], np.dot(A @ u, A @ u) / 2, rtol=1e-10)
        assert np.isnan(res.values[1:]).all()
        assert res.mean() == pytest.approx(res.values[0])


@pytest.mark.parametrize("boxname", ["cubic", "tilted", "slab"])
def test_numpy_matches_loop_reference(boxname, rng, shear_tools):
    ref = random_frame(BOXES[boxname](), rng, n=250)
    w = np.zeros((2, 250, 3))
    w[1] = rng.normal(0, 0.3, size=(250, 3))
    frames, _ = shear_tools["sheared_frames"](ref, [0.0, 1.3], nonaffine=w)
    b = d2min(ref, frames[1], cutoff=3.0, method="loop")
    for method in ("numba", "numpy"):
        a = d2min(ref, frames[1], cutoff=3.0, method=method)
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.n_neighbors, b.n_neighbors)
        np.testing.assert_allclose(a.values[a.valid], b.values[b.valid], rtol=1e-8, atol=1e-12)
    assert np.all(b.values[b.valid] > 0)


def test_coplanar_and_sparse_particles_are_flagged_not_poisoning():
    box = gelnet.Box.cube(20)
    # particle 0 with four coplanar neighbours (z = 0), far from a second, 3-D cluster
    plane = [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
    cluster = np.array([[6, 6, 6], [7, 6, 6], [6, 7, 6], [6, 6, 7], [5, 6, 6], [6, 5, 6], [6, 6, 5]], float)
    ref = gelnet.Frame(np.vstack([plane, cluster]), 0.3, box)
    cur = ref.replace(positions=ref.positions + np.r_[np.zeros((5, 3)), 0.05 * np.eye(3)[[0, 1, 2, 0, 1, 2, 0]]])
    res = d2min(ref, cur, cutoff=1.05)
    res2 = d2min(ref, cur, cutoff=1.05, method="numpy")
    np.testing.assert_array_equal(res.valid, res2.valid)
    assert not res.valid[0]  # coplanar shell: X singular
    assert res.valid[5]  # centre of the 3-D cluster
    assert not res.valid[1:5].any()  # one neighbour each
    assert np.isfinite(res.mean())
    df = res.to_dataframe()
    assert list(df.columns) == ["id", "d2min", "valid", "n_neighbors"]


def test_errors():
    box = gelnet.Box.cube(5)
    f = gelnet.Frame(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], 0.3, box)
    with pytest.raises(BoxTooSmallError):
        d2min(f, f, cutoff=3.0)
    with pytest.raises(InvalidInputError, match="'cutoff'"):
        d2min(f, f, cutoff=-1)
    with pytest.raises(InvalidInputError, match="'method'"):
        d2min(f, f, cutoff=1.0, method="fast")
    with pytest.raises(InvalidInputError, match="missing"):
        d2min(f, f.select([0]), cutoff=1.0)


def _series_frames(rng, shear_tools, n=200, k=6):
    ref = random_frame(gelnet.Box.cube(14), rng, n=n)
    gam = np.linspace(0, 1.5, k)
    w = np.cumsum(rng.normal(0, 0.05, size=(k, n, 3)), axis=0)
    w[0] = 0
    frames, _ = shear_tools["sheared_frames"](ref, gam, nonaffine=w)
    frames[3] = shear_tools["shuffled"](frames[3], rng)
    return ref, frames, gam


def test_series_matches_two_frame_d2min_and_class_means(rng, shear_tools):
    ref, frames, gam = _series_frames(rng, shear_tools)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gelnet.errors.OverlapWarning)  # random points overlap
        net = gelnet.topology.contact_network(ref, delta=0.2)
    cls = {"first": np.arange(net.n_bonds) % 2 == 0, "none": np.zeros(net.n_bonds, bool)}
    ser = d2min_series(frames, cutoff=2.5, classes=cls, network=net, keep_values=True, start=1)
    np.testing.assert_allclose(ser.strain, gam[1:])
    in_first = np.zeros(ref.n_particles, bool)
    in_first[net.i[cls["first"]]] = True
    in_first[net.j[cls["first"]]] = True
    t = ser.table
    for row, k in enumerate(range(1, len(frames))):
        one = d2min(ref, frames[k], cutoff=2.5)
        np.testing.assert_allclose(ser.values[row], one.values, rtol=1e-9, atol=1e-12, equal_nan=True)
        sub = t[t.frame == k].set_index("class")
        assert sub.loc["all", "mean"] == pytest.approx(np.mean(one.values[one.valid]))
        m = in_first & one.valid
        assert sub.loc["first", "mean"] == pytest.approx(np.mean(one.values[m]))
        assert sub.loc["first", "n_valid"] == m.sum()
        assert sub.loc["none", "n_particles"] == 0 and np.isnan(sub.loc["none", "mean"])


def test_series_process_and_dask_backends_equal_serial(rng, shear_tools):
    ref, frames, _ = _series_frames(rng, shear_tools)
    a = d2min_series(frames, cutoff=2.5).table
    np.testing.assert_allclose(a["mean"], d2min_series(frames, cutoff=2.5, method="numpy").table["mean"], rtol=1e-9, atol=1e-12)
    b = d2min_series(frames, cutoff=2.5, backend="processes", n_jobs=2).table
    np.testing.assert_allclose(a["mean"], b["mean"], rtol=1e-9, atol=1e-12)
    pytest.importorskip("dask")
    c = d2min_series(frames, cutoff=2.5, backend="dask").table
    np.testing.assert_allclose(a["mean"], c["mean"], rtol=1e-9, atol=1e-12)


def test_strain_change_must_be_a_finite_number():
    from gelnet.errors import InvalidInputError
    from gelnet.yielding import d2min

    rng = np.random.default_rng(0)
    ref = gelnet.Frame(rng.random((50, 3)) * 8 - 4, 0.5, gelnet.Box.cube(8))
    for bad in (float("nan"), "a"):
        with pytest.raises(InvalidInputError, match="'strain_change' parameter of d2min"):
            d2min(ref, ref, cutoff=2.0, strain_change=bad)
