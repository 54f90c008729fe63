"""Shared fixtures: strict numerics, seeds, and small systems in every box shape."""

from __future__ import annotations

import os

import numpy as np
import pytest

import gelnet  # noqa: F401
from helpers import BOXES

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


@pytest.fixture(params=sorted(BOXES))
def any_box(request):
    return BOXES[request.param]()
