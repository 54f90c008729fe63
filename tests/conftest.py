"""Shared fixtures: strict numerics, seeds, and small systems in every box shape."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import gelnet  # noqa: F401
from helpers import BOXES

# Seeds differ per run unless GELNET_TEST_SEED pins them: tests must pass for any seed.
_BASE_SEED = int(os.environ.get("GELNET_TEST_SEED", np.random.SeedSequence().entropy % 2**31))


def _hoomd_required() -> bool:
    """HOOMD tests must run (never skip) when CI says so or the authors' wheel is vendored beside the repository.

    Two triggers, either suffices: ``GELNET_REQUIRE_HOOMD=1`` (set by ``.ci/run`` after installing the wheel) and
    a ``../shared/vendor/hoomd-*.whl`` next to the checkout (so a developer's plain ``python -m pytest`` in such a
    checkout is held to the same rule). Elsewhere (no wheel, no variable) HOOMD tests may skip.
    """
    if os.environ.get("GELNET_REQUIRE_HOOMD", "") == "1":
        return True
    vendor = Path(__file__).resolve().parents[1].parent / "shared" / "vendor"
    return any(vendor.glob("hoomd-*.whl"))


HOOMD_REQUIRED = _hoomd_required()


def _is_hoomd_skip(report) -> bool:
    """A skip whose reason names HOOMD (the reason only: paths may contain the word); an xfail is no skip."""
    if hasattr(report, "wasxfail"):
        return False
    lr = report.longrepr
    reason = lr[2] if isinstance(lr, tuple) and len(lr) == 3 else str(lr or "")
    return "hoomd" in str(reason).lower()


def pytest_report_header(config):
    return (f"gelnet test seed base: GELNET_TEST_SEED={_BASE_SEED}; HOOMD tests "
            + ("required (a skip fails)" if HOOMD_REQUIRED else "may skip"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if HOOMD_REQUIRED and rep.skipped and _is_hoomd_skip(rep):
        rep.outcome = "failed"
        rep.longrepr = ("HOOMD test skipped while HOOMD is required (vendored wheel / GELNET_REQUIRE_HOOMD): "
                        f"{rep.longrepr}")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    rep = outcome.get_result()
    if HOOMD_REQUIRED and rep.skipped and _is_hoomd_skip(rep):
        rep.outcome = "failed"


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
