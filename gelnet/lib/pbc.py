"""The one minimum image of gelnet's kernels: fractional rounding along the periodic axes.

Separations are taken to fractional coordinates ``s = M^{-1} d``, the periodic components rounded away
(``s_k -= rint(s_k)``) and mapped back with the box matrix. :meth:`gelnet.Box.minimum_image` is the numpy form
of the same rule (the data model cannot import from here); this module holds the forms that numba kernels and
array-level references call, so that the contact cell list, the FIRE pair list and the reference loops agree
bit for bit. The perpendicular-width guard that makes the rule exact is checked by the callers
(``BoxTooSmallError``).
"""

from __future__ import annotations

import numba as nb  # importing numba compiles nothing; kernels compile on first call, cached on disk
import numpy as np

__all__ = ["minimum_image_fractional", "minimum_image_fractional_numpy"]


@nb.njit(cache=True, nogil=True)
def minimum_image_fractional(d, periodic):
    """Round the periodic components of one fractional separation ``d`` (3,) away, in place (numba)."""
    for k in range(3):
        if periodic[k]:
            d[k] -= np.rint(d[k])


def minimum_image_fractional_numpy(s, periodic):
    """Round the periodic components of fractional separations ``s`` (..., 3) away, in place; returns ``s``."""
    per = np.asarray(periodic, dtype=bool)
    s[..., per] -= np.rint(s[..., per])
    return s
