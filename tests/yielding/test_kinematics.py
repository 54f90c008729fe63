"""Strain through tilt flips, Lees-Edwards displacements, frame selection errors."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import InvalidInputError
from gelnet.yielding import accumulated_strain, displacements, unwrap_tilt
from helpers import BOXES, random_frame


@pytest.mark.parametrize("lx", [10.0, 15.0])
def test_strain_recovered_through_several_tilt_flips(lx, rng, shear_tools):
    box = gelnet.Box(lx, 10.0, 10.0)
    ref = random_frame(box, rng, n=20)
    inc = rng.uniform(0.05, 0.3, size=30)  # below half a flip per frame
    gam = np.concatenate([[0.0], np.cumsum(inc)])  # up to ~9: many flips
    frames, _ = shear_tools["sheared_frames"](ref, gam)
    xy = np.array([f.box.xy for f in frames])
    assert np.all(np.abs(xy) <= lx / 20 + 1e-12)
    ratio = lx / 10.0
    assert (np.abs(np.diff(xy)) > ratio / 2).sum() >= 3  # several flips really happened
    got = accumulated_strain([f.replace(strain=0.0) for f in frames], source="tilt")
    np.testing.assert_allclose(got, gam, atol=1e-12)
    np.testing.assert_allclose(unwrap_tilt(xy, ratio=ratio), gam, atol=1e-12)
    # auto: the frames' strain when they carry one, the tilt otherwise
    np.testing.assert_allclose(accumulated_strain(frames), gam)
    np.testing.assert_allclose(accumulated_strain([f.replace(strain=0.0) for f in frames]), gam, atol=1e-12)


def test_strain_from_rate_and_selection():
    box = gelnet.Box.cube(10)
    frames = [gelnet.Frame([[0.0, 0, 0]], 0.5, box, time=2.0 * k) for k in range(6)]
    np.testing.assert_allclose(accumulated_strain(frames, source="rate", shear_rate=0.01), 0.02 * np.arange(6))
    np.testing.assert_allclose(accumulated_strain(frames, source="rate", shear_rate=0.01, start=2, step=2), [0, 0.04])
    np.testing.assert_allclose(accumulated_strain(frames, source="rate", shear_rate=0.01, frames=[1, 4]), [0, 0.06])


def test_frame_selection_errors():
    box = gelnet.Box.cube(10)
    frames = [gelnet.Frame([[0.0, 0, 0]], 0.5, box) for _ in range(4)]
    with pytest.raises(InvalidInputError, match="either 'frames' or 'start'"):
        accumulated_strain(frames, frames=[0, 1], start=1)
    with pytest.raises(InvalidInputError, match="'step'"):
        accumulated_strain(frames, step=0)
    with pytest.raises(InvalidInputError, match="must index"):
        accumulated_strain(frames, frames=[0, 9])
    with pytest.raises(InvalidInputError, match="empty"):
        accumulated_strain(frames, start=3, stop=1)
    with pytest.raises(InvalidInputError, match="'source'"):
        accumulated_strain(frames, source="nope")
    with pytest.raises(InvalidInputError, match="trajectory"):
        accumulated_strain(42)


@pytest.mark.parametrize("images", [False, True])
@pytest.mark.parametrize("boxname", ["cubic", "tilted", "orthorhombic", "slab"])
def test_displacements_track_continuous_motion(boxname, images, rng, shear_tools):
    box = BOXES[boxname]()
    ref = random_frame(box, rng, n=60)
    gam = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.4, size=12))])
    # non-affine random walk: steps of 0.5 length units, many box lengths... of relative motion accumulate
    w = np.cumsum(rng.normal(0, 0.5, size=(len(gam), ref.n_particles, 3)), axis=0)
    w[0] = 0
    frames, R = shear_tools["sheared_frames"](ref, gam, nonaffine=w, images=images)
    frames[5] = shear_tools["shuffled"](frames[5], rng)
    frames[-1] = shear_tools["shuffled"](frames[-1], rng)
    got = displacements(frames, reference=0, target=-1)
    np.testing.assert_allclose(got, R[-1] - R[0], atol=1e-9)
    # Backwards from a frame whose wrapped positions are other images than R[-1]: the image
    # followed is the wrapped one, r = R[-1] + L, and its lattice offset L is carried by the flow.
    back = displacements(frames, reference=-1, target=2)
    ids = frames[-1].ids
    L = frames[-1].positions - R[-1][ids]
    def mu(g):
        m = np.array(box.matrix)
        m[0, 1] = (box.xy + g) * box.Ly
        return m
    F = mu(gam[2]) @ np.linalg.inv(mu(gam[-1]))
    expected = (R[2][ids] + L @ F.T) - (R[-1][ids] + L)
    np.testing.assert_allclose(back, expected, atol=1e-9)


def test_displacements_with_images_survive_large_steps(rng, shear_tools):
    """Without flips, images make steps longer than half a box exact; minimum image cannot."""
    box = gelnet.Box.cube(10)
    ref = random_frame(box, rng, n=30)
    gam = np.array([0.0, 0.1, 0.2])
    w = np.zeros((3, 30, 3))
    w[1, :, 2] = 7.0  # 0.7 box lengths in z in one stored step
    w[2, :, 2] = 7.0
    frames, R = shear_tools["sheared_frames"](ref, gam, nonaffine=w, images=True)
    np.testing.assert_allclose(displacements(frames, target=2), R[2] - R[0], atol=1e-9)
    naive = displacements(frames, target=2, use_images=False)
    assert not np.allclose(naive, R[2] - R[0])


def test_a_strain_source_that_disagrees_with_the_box_tilt_is_said():
    """strain='rate' with a wrong rate (or a wrong strain array) put the affine map off the box: bonds broke under a
    shear that breaks none, silently."""
    import warnings

    from gelnet.errors import GelnetWarning
    from gelnet.yielding import affine_map

    ref = gelnet.Box.cube(10.0)
    cur = ref.sheared(0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GelnetWarning)
        affine_map(ref, cur, 0.05)
        affine_map(ref, ref.sheared(0.05 + 1.0 - 1.0), 0.05)
        affine_map(ref, ref.sheared(-0.45), 0.55)  # after a flip (rho = 1)
    with pytest.warns(GelnetWarning, match="does not match the box tilt"):
        affine_map(ref, cur, 0.10)
