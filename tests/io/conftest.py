"""Fixtures for the reader tests: a reference frame in a tilted or orthorhombic box, and a frame comparison.

Test modules get the helpers through fixtures (``make_frame``, ``same_frame``): with pytest's importlib
import mode a sibling helper module is not importable, and a package named ``io`` would shadow the stdlib.
"""

from __future__ import annotations

import numpy as np
import pytest

import gelnet

RADIUS = {"S": 0.5, "L": 1.0}


def _make_frame(rng, *, tilted=True, n=40, step=3, strain=0.0):
    """Bimodal frame with types S/L (radii 0.5/1.0), positions inside the box, ids 0..n-1."""
    box = gelnet.Box(10.0, 11.0, 12.0, xy=0.3, xz=-0.2, yz=0.1) if tilted else gelnet.Box(10.0, 11.0, 12.0)
    pos = box.cartesian(rng.uniform(-0.45, 0.45, size=(n, 3)))
    typeid = rng.integers(0, 2, size=n)
    typeid[:2] = [0, 1]  # both types present
    types = ("S", "L")
    radii = np.array([RADIUS[types[t]] for t in typeid])
    return gelnet.Frame(pos, radii, box, typeid=typeid, types=types, step=step, strain=strain)


def _assert_same_frame(got, want, *, atol=0.0, box_atol=None, type_map=None, ids=None, check_images=False):
    """Compare two frames: box matrix, positions (modulo the periodic box), radii, type names, ids."""
    box_atol = atol if box_atol is None else box_atol
    assert got.n_particles == want.n_particles
    np.testing.assert_allclose(got.box.matrix, want.box.matrix, rtol=0, atol=box_atol + 1e-12)
    assert got.box.periodic == want.box.periodic
    d = got.positions - want.positions
    if want.box.is_periodic:
        d = want.box.minimum_image(d)
    np.testing.assert_allclose(d, 0.0, rtol=0, atol=atol + 1e-12)
    np.testing.assert_allclose(got.radii, want.radii, rtol=1e-6 if atol else 0, atol=0)
    names = want.type_names if type_map is None else np.array([type_map[t] for t in want.type_names])
    np.testing.assert_array_equal(got.type_names, names)
    if ids is not None:
        np.testing.assert_array_equal(got.ids, ids)
    if check_images:
        np.testing.assert_array_equal(got.images, want.images)


@pytest.fixture
def make_frame():
    """Factory ``make_frame(rng, *, tilted=True, n=40, step=3, strain=0.0)``."""
    return _make_frame


@pytest.fixture
def same_frame():
    """``same_frame(got, want, *, atol, box_atol, type_map, ids, check_images)`` asserts two frames agree."""
    return _assert_same_frame


@pytest.fixture(params=[True, False], ids=["tilted", "orthorhombic"])
def tilted(request):
    return request.param


@pytest.fixture
def frame(rng, tilted):
    return _make_frame(rng, tilted=tilted)
