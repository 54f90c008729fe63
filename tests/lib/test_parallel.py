"""gelnet.lib.numba_threads: set, clamp and restore numba's thread count."""

import numba
import pytest

from gelnet.lib import numba_threads


def test_sets_clamps_and_restores():
    before = numba.get_num_threads()
    with numba_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with numba_threads(10**6):
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    with numba_threads(0):
        assert numba.get_num_threads() == 1
    with numba_threads(None):
        assert numba.get_num_threads() == before


def test_restores_after_an_error():
    before = numba.get_num_threads()
    with pytest.raises(RuntimeError):
        with numba_threads(1):
            raise RuntimeError("boom")
    assert numba.get_num_threads() == before
