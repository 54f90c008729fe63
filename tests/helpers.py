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


def lattice(n_axes, L=10.0, a=1.0, box=None):
    """Touching spheres along the first ``n_axes`` axes of a periodic cube (a simple-cubic line, sheet or crystal)."""
    m = int(round(L / (2 * a)))
    ranges = [np.arange(m) if d < n_axes else np.array([0]) for d in range(3)]
    grid = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, 3) * 2 * a - L / 2 + a
    return gelnet.Frame(grid, a, box or gelnet.Box(L, L, L))
