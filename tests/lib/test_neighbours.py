"""gelnet.lib.neighbours and gelnet.lib.pbc: the one cell list, counting sort, pair CSR and minimum image."""

import numpy as np

from gelnet.lib.neighbours import cell_list_contacts, counting_sort, gap_pairs, pair_csr
from gelnet.lib.pbc import minimum_image_fractional_numpy

from helpers import random_frame


def test_counting_sort_and_pair_csr_match_numpy(rng):
    for n, m in ((1, 0), (7, 40), (300, 2000)):
        keys = rng.integers(0, n, m).astype(np.int64)
        start, order = counting_sort(keys, n)
        np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
        np.testing.assert_array_equal(start, np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=n))]))
        pi = np.sort(rng.integers(0, n, m)).astype(np.int64)
        pj = rng.integers(0, n, m).astype(np.int64)
        fstart, pstart, inc = pair_csr(pi, pj, n)
        for p in range(n):
            np.testing.assert_array_equal(np.arange(fstart[p], fstart[p + 1]), np.flatnonzero(pi == p))
            np.testing.assert_array_equal(inc[pstart[p]:pstart[p + 1]], np.flatnonzero(pj == p))


def test_gap_pairs_and_cell_list_match_brute_force(any_box, rng):
    frame = random_frame(any_box, rng, n=300)
    x, box, radii = frame.positions, frame.box, frame.radii
    gap = 0.3
    d = box.minimum_image(x[None, :, :] - x[:, None, :])
    h = np.linalg.norm(d, axis=-1) - radii[:, None] - radii[None, :]
    bi, bj = np.nonzero(np.triu(h <= gap, 1))
    want = set(zip(bi.tolist(), bj.tolist()))
    i, j = gap_pairs(x, box, radii, gap)
    assert set(zip(i.tolist(), j.tolist())) == want and len(i) == len(want)
    ci, cj, vec, hh = cell_list_contacts(box.fractional(x), box.matrix, box.periodic, radii, gap,
                                         2 * float(radii.max()) + gap)
    assert set(zip(ci.tolist(), cj.tolist())) == want
    np.testing.assert_allclose(hh, h[ci, cj], atol=1e-12)
    np.testing.assert_allclose(vec, d[ci, cj], atol=1e-12)


def test_minimum_image_matches_box(any_box, rng):
    v = any_box.cartesian(rng.random((50, 3)) * 4 - 2)
    s = minimum_image_fractional_numpy(v @ any_box.inverse.T, any_box.periodic)
    np.testing.assert_allclose(s @ any_box.matrix.T, any_box.minimum_image(v), atol=1e-12)

