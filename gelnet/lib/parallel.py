"""Thread counts of numba's parallel kernels, set for a block and restored after it."""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["numba_threads"]


@contextmanager
def numba_threads(n: int | None):
    """Run the block with numba's thread count set to ``n`` (clamped to 1..NUMBA_NUM_THREADS); restore it after.

    ``None`` leaves the count alone. The previous count is restored even when the block raises.

    Examples
    --------
    >>> import numba
    >>> before = numba.get_num_threads()
    >>> with numba_threads(1):
    ...     numba.get_num_threads()
    1
    >>> numba.get_num_threads() == before
    True
    """
    if n is None:
        yield
        return
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(old)
