"""Reference contact searches (O(N^2) numpy, scipy cKDTree) beside the numba cell list of :mod:`gelnet.lib.neighbours`.

Every function returns every pair i < j whose minimum-image centre distance is <= ``rcut`` and surface gap
<= ``delta``, as (i, j, vectors, h). The cell list itself (``cell_list_contacts``) lives in
:mod:`gelnet.lib.neighbours` and is re-exported here.
"""

from __future__ import annotations

import numpy as np

from ..lib.neighbours import cell_list_contacts
from ..lib.pbc import minimum_image_fractional_numpy


__all__ = ["cell_list_contacts", "brute_force_contacts", "kdtree_contacts"]


def brute_force_contacts(s, matrix, periodic, radii, delta, chunk: int = 2048):
    """O(N^2) reference: every pair, minimum image by fractional rounding, numpy only."""
    n = len(s)
    per = np.asarray(periodic, dtype=bool)
    out_i, out_j, out_v, out_h = [], [], [], []
    for a in range(0, n, chunk):
        sa = s[a : a + chunk]
        d = s[None, :, :] - sa[:, None, :]
        minimum_image_fractional_numpy(d, per)
        v = d @ matrix.T
        r = np.sqrt(np.einsum("abk,abk->ab", v, v))
        h = r - radii[a : a + chunk, None] - radii[None, :]
        ii, jj = np.nonzero(h <= delta)
        ii = ii + a
        keep = jj > ii
        ii, jj = ii[keep], jj[keep]
        out_i.append(ii)
        out_j.append(jj)
        out_v.append(v[ii - a, jj])
        out_h.append(h[ii - a, jj])
    if not out_i:
        return (np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)), np.empty(0))
    return (
        np.concatenate(out_i).astype(np.int64),
        np.concatenate(out_j).astype(np.int64),
        np.concatenate(out_v),
        np.concatenate(out_h),
    )


def kdtree_contacts(positions, box, radii, delta, rcut):
    """scipy cKDTree candidates (orthorhombic periodic or open boxes only), distances in float64."""
    from scipy.spatial import cKDTree

    per = np.asarray(box.periodic, dtype=bool)
    if per.any():
        if not box.is_orthorhombic:
            raise ValueError("kdtree supports orthorhombic boxes only")
        L = np.array([box.Lx, box.Ly, box.Lz])
        if not per.all():
            raise ValueError("kdtree supports fully periodic or fully open boxes only")
        s = box.fractional(positions)
        s -= np.floor(s + 0.5)
        pts = (s + 0.5) * L
        pts = np.where(pts >= L, pts - L, pts)
        tree = cKDTree(pts, boxsize=L)
    else:
        tree = cKDTree(positions)
    pairs = tree.query_pairs(rcut, output_type="ndarray")
    if len(pairs) == 0:
        return (np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)), np.empty(0))
    i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    swap = i > j
    i[swap], j[swap] = j[swap], i[swap]
    v = box.minimum_image(positions[j] - positions[i])
    h = np.linalg.norm(v, axis=1) - radii[i] - radii[j]
    keep = h <= delta
    return i[keep], j[keep], v[keep], h[keep]
