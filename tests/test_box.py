"""Box: construction, conversions, minimum image and wrapping against brute force."""

import itertools

import numpy as np
import pytest

import gelnet
from gelnet.errors import GelnetError, InvalidInputError


def brute_minimum_image(box, v, reach=2):
    """Shortest image by trying every lattice translation within +-reach (periodic axes only)."""
    rng = [range(-reach, reach + 1) if p else [0] for p in box.periodic]
    shifts = np.array([box.matrix @ np.array(n) for n in itertools.product(*rng)])
    cand = v[:, None, :] + shifts[None, :, :]
    best = np.argmin(np.einsum("abk,abk->ab", cand, cand), axis=1)
    return cand[np.arange(len(v)), best]


def test_matrix_columns_are_box_vectors():
    box = gelnet.Box(10, 12, 14, xy=0.5, xz=-0.25, yz=0.1)
    np.testing.assert_allclose(box.matrix[:, 0], [10, 0, 0])
    np.testing.assert_allclose(box.matrix[:, 1], [6, 12, 0])
    np.testing.assert_allclose(box.matrix[:, 2], [-3.5, 1.4, 14])
    assert box.volume == pytest.approx(10 * 12 * 14)
    assert box.volume == pytest.approx(abs(np.linalg.det(box.matrix)))


def test_mdanalysis_lengths_angles_of_tilted_box():
    # The case MDAnalysis gets wrong when reading GSD: [10, 10, 10, xy=0.5]
    box = gelnet.Box(10, 10, 10, xy=0.5)
    lengths, angles = box.to_lengths_angles()
    np.testing.assert_allclose(lengths, [10, np.hypot(10, 5), 10])
    np.testing.assert_allclose(angles, [90, 90, np.degrees(np.arctan2(10, 5))])
    assert angles[2] == pytest.approx(63.43, abs=0.01)
    back = gelnet.Box.from_lengths_angles(lengths, angles)
    assert back.isclose(box)


@pytest.mark.parametrize("tilts", [(0, 0, 0), (0.5, 0, 0), (0.3, -0.4, 0.2), (-0.5, 0.5, -0.5)])
def test_round_trips_vectors_and_angles(tilts):
    box = gelnet.Box(9, 11, 13, *tilts)
    b2, rot = gelnet.Box.from_vectors(box.to_vectors())
    assert b2.isclose(box)
    np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)
    b3 = gelnet.Box.from_lengths_angles(*box.to_lengths_angles())
    assert b3.isclose(box, rtol=1e-9, atol=1e-9)
    assert gelnet.Box.from_matrix(box.matrix) == box


def test_from_vectors_rotates_general_cell(rng):
    box = gelnet.Box(9, 11, 13, 0.3, -0.2, 0.1)
    # random rotation of the whole cell
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    rotated_rows = (q @ box.matrix).T
    b2, rot = gelnet.Box.from_vectors(rotated_rows)
    assert b2.isclose(box, rtol=1e-9, atol=1e-9)
    pts = rng.normal(size=(5, 3))
    np.testing.assert_allclose((q @ pts.T).T @ rot.T, pts, atol=1e-9)


def test_left_handed_cell_is_rejected():
    with pytest.raises(InvalidInputError, match="right-handed"):
        gelnet.Box.from_vectors(np.diag([1.0, 1.0, -1.0]))


@pytest.mark.parametrize("bad", [dict(Lx=0), dict(Lx=-1), dict(Ly=np.nan), dict(xy=np.inf)])
def test_invalid_boxes_raise_typed_errors(bad):
    args = dict(Lx=10, Ly=10, Lz=10, xy=0)
    args.update(bad)
    with pytest.raises(InvalidInputError) as info:
        gelnet.Box(**args)
    assert isinstance(info.value, (GelnetError, ValueError))
    assert "parameter of Box" in str(info.value)


def test_minimum_image_matches_brute_force(any_box, rng):
    v = (rng.random((300, 3)) - 0.5) * 3 * max(any_box.Lx, any_box.Ly, any_box.Lz)
    got = any_box.minimum_image(v)
    want = brute_minimum_image(any_box, v)
    # both are images of v ...
    diff = any_box.fractional(got - v)
    for k in range(3):
        if any_box.periodic[k]:
            np.testing.assert_allclose(diff[:, k], np.rint(diff[:, k]), atol=1e-9)
        else:
            np.testing.assert_allclose(diff[:, k], 0, atol=1e-9)
    # ... and rounding is exact for every vector shorter than half the narrowest width
    short = np.linalg.norm(want, axis=1) < 0.5 * any_box.widths[list(np.flatnonzero(any_box.periodic))].min() if any_box.is_periodic else np.ones(len(v), bool)
    np.testing.assert_allclose(got[short], want[short], atol=1e-9)


def test_wrap_and_unwrap(any_box, rng):
    pos = any_box.cartesian((rng.random((200, 3)) - 0.5) * 5)
    wrapped, images = any_box.wrap(pos, return_images=True)
    s = any_box.fractional(wrapped)
    for k in range(3):
        if any_box.periodic[k]:
            assert np.all(s[:, k] >= -0.5) and np.all(s[:, k] < 0.5)
        else:
            assert np.all(images[:, k] == 0)
    np.testing.assert_allclose(any_box.unwrap(wrapped, images), pos, atol=1e-9)


def test_bounding_box_is_open_and_contains_points(rng):
    pts = rng.normal(size=(50, 3)) * [1, 2, 5]
    box = gelnet.Box.bounding(pts, padding=1.0)
    assert box.periodic == (False, False, False)
    s = box.fractional(pts)
    assert np.all(np.abs(s) <= 0.5)
    np.testing.assert_allclose(box.minimum_image(pts), pts)


def test_box_is_immutable_and_hashable():
    box = gelnet.Box(10, 10, 10)
    with pytest.raises(AttributeError):
        box.Lx = 3
    with pytest.raises(ValueError):
        box.matrix[0, 0] = 1
    assert hash(box) == hash(gelnet.Box(10, 10, 10))
    assert box != gelnet.Box(10, 10, 10, periodic=(True, True, False))


def test_apply_shear_is_affine(rng):
    box = gelnet.Box(9, 11, 13, 0.2, -0.1, 0.3)
    gamma = float(rng.uniform(-1, 1))
    F = np.eye(3)
    F[0, 1] = gamma
    np.testing.assert_allclose(box.apply_shear(gamma).matrix, F @ box.matrix, atol=1e-12)
    # sheared() only sets the tilt: the same as apply_shear when yz == 0
    flat = gelnet.Box(9, 11, 13, 0.2, -0.1, 0.0)
    assert flat.sheared(0.2 + gamma).isclose(flat.apply_shear(gamma))


@pytest.mark.parametrize("bad", ["off", ["False"] * 3, 0, None, (1, 0, 1), (True, False)])
def test_periodic_must_be_bools(bad):
    with pytest.raises(InvalidInputError, match="'periodic' parameter of Box must be a bool or 3 bools"):
        gelnet.Box(10, 10, 10, periodic=bad)
