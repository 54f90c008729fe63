"""Shared fixtures: strict numerics, seeds, and small systems in every box shape."""

from __future__ import annotations

import os

import numpy as np
import pytest

import gelnet

# Seeds differ per run unless GELNET_TEST_SEED pins them: tests must pass for any seed.
_BASE_SEED = int(os.environ.get("GELNET_TEST_SEED", np.random.SeedSequence().entropy % 2**31))


def pytest_report_header(config):
    return f"gelnet test seed base: GELNET_TEST_SEED={_BASE_SEED}"


@pytest.fixture(autouse=True)
def _strict_numpy():
    old = np.seterr(all="raise")
    yield
    np.seterr(**old)


@pytest.fixture(params=[0, 1, 2], ids=lambda k: f"seed{k}")
def seed(request):
    """Three seeds per test, offset from a per-run base (printed in the header) so every run explores new ones."""
    return _BASE_SEED + 7919 * request.param


@pytest.fixture
def rng(seed):
    return np.random.default_rng(seed)


BOXES = {
    "cubic": lambda: gelnet.Box(16, 16, 16),
    "orthorhombic": lambda: gelnet.Box(14, 17, 20),
    "tilted": lambda: gelnet.Box(16, 16, 16, xy=0.4, xz=-0.3, yz=0.25),
    "sheared": lambda: gelnet.Box(16, 16, 16, xy=-0.5),
    "open": lambda: gelnet.Box(16, 16, 16, periodic=(False, False, False)),
    "slab": lambda: gelnet.Box(16, 16, 16, xy=0.3, periodic=(True, True, False)),
}


@pytest.fixture(params=sorted(BOXES))
def any_box(request):
    return BOXES[request.param]()


def random_frame(box, rng, n=400, ratio=2.0, small=0.5):
    """Random (possibly overlapping) points in a box, bimodal radii small and small*ratio."""
    s = rng.random((n, 3)) - 0.5
    pos = box.cartesian(s)
    radii = np.where(rng.random(n) < 0.5, small, small * ratio)
    return gelnet.Frame(pos, radii, box)
