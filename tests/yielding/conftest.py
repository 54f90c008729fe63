"""Fixtures of the yielding tests: synthetic sheared trajectories with known continuous motion."""

from __future__ import annotations

import numpy as np
import pytest

import gelnet


def wrap_tilt(xy: float, ratio: float) -> float:
    """HOOMD-style flipped tilt: xy mapped into [-ratio/2, ratio/2)."""
    return float(xy - np.floor(xy / ratio + 0.5) * ratio)


def sheared_frames(ref, gammas, *, nonaffine=None, images=False, flip=True):
    """Frames of ``ref`` under simple shear gamma_k (xy plane) plus known non-affine displacements.

    Continuous positions R_k = F_k R_0 + w_k with F_k = M_u(k) M_0^{-1} (the box with
    unwrapped tilt xy_0 + gamma_k); the stored box has the tilt flipped into
    [-Lx/2Ly, Lx/2Ly) when ``flip``; positions are wrapped into it (images kept if asked).
    Returns (frames, R) with R (K, N, 3) the continuous positions.
    """
    box0 = ref.box
    ratio = box0.Lx / box0.Ly
    out, Rs = [], []
    for k, g in enumerate(gammas):
        xy_u = box0.xy + g
        mu = np.array(box0.matrix)
        mu[0, 1] = xy_u * box0.Ly
        F = mu @ box0.inverse
        R = ref.positions @ F.T
        if nonaffine is not None:
            R = R + nonaffine[k]
        box = box0.sheared(wrap_tilt(xy_u, ratio) if flip else xy_u)
        pos, img = box.wrap(R, return_images=True)
        out.append(
            gelnet.Frame(pos, ref.radii, box, ids=ref.ids, typeid=ref.typeid, types=ref.types, strain=g,
                         step=k, time=0.1 * k, images=img if images else None)
        )
        Rs.append(R)
    return out, np.array(Rs)


def shuffled(frame, rng):
    """The same frame with its particles in a random order (ids kept)."""
    perm = rng.permutation(frame.n_particles)
    return frame.select(perm)


@pytest.fixture
def shear_tools():
    return {"sheared_frames": sheared_frames, "shuffled": shuffled, "wrap_tilt": wrap_tilt}
