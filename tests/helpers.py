"""Helpers shared by the tests (importable as `helpers`: pytest puts tests/ on sys.path)."""

import numpy as np

import gelnet

BOXES = {
    "cubic": lambda: gelnet.Box(16, 16, 16),
    "orthorhombic": lambda: gelnet.Box(14, 17, 20),
    "tilted": lambda: gelnet.Box(16, 16, 16, xy=0.4, xz=-0.3, yz=0.25),
    "sheared": lambda: gelnet.Box(16, 16, 16, xy=-0.5),
    "open": lambda: gelnet.Box(16, 16, 16, periodic=(False, False, False)),
    "slab": lambda: gelnet.Box(16, 16, 16, xy=0.3, periodic=(True, True, False)),
}



def random_frame(box, rng, n=400, ratio=2.0, small=0.5):
    """Random (possibly overlapping) points in a box, bimodal radii small and small*ratio."""
    s = rng.random((n, 3)) - 0.5
    pos = box.cartesian(s)
    radii = np.where(rng.random(n) < 0.5, small, small * ratio)
    return gelnet.Frame(pos, radii, box)
