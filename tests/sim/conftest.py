"""Small scenes for the simulation tests."""

from __future__ import annotations

import pytest

import gelnet.sim as gs


def tiny(**changes):
    """A ~100-colloid bimodal implicit-solvent scene with short stages; ``changes`` use "section.key" names."""
    base = {
        "name": "tiny",
        "system": {"L": 16.0, "phi": 0.2, "large_fraction": 0.5},
        "protocol": {"seed": 3, "equilibrate": 0.2, "gelate": 1.0},
        "output": {"frame_period": 200, "log_period": 50, "checkpoint_period": 5000},
    }
    scene = gs.Scene.from_dict(base)
    return scene.replace(**changes) if changes else scene


@pytest.fixture
def tiny_scene():
    return tiny
