"""Validation of public arguments, in one place and with one message form.

Messages read: "The 'delta' parameter of contact_network must be a float > 0. Got -1 instead."
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "check_array",
    "check_choice",
    "check_float",
    "check_int",
    "check_rng",
    "check_frames_selection",
]


def _fmt(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _fail(name: str, func: str, expected: str, value: Any) -> InvalidInputError:
    return InvalidInputError(
        f"The {name!r} parameter of {func} must be {expected}. Got {_fmt(value)} instead."
    )


def check_float(
    value: Any,
    name: str,
    func: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    allow_none: bool = False,
) -> float | None:
    """Return ``value`` as a finite float inside the given bounds, or raise InvalidInputError."""
    if value is None and allow_none:
        return None
    parts = []
    if low is not None:
        parts.append(f"{'>=' if low_inclusive else '>'} {low:g}")
    if high is not None:
        parts.append(f"{'<=' if high_inclusive else '<'} {high:g}")
    expected = "a finite float" + (" " + " and ".join(parts) if parts else "")
    if allow_none:
        expected += " or None"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(name, func, expected, value)
    out = float(value)
    if not np.isfinite(out):
        raise _fail(name, func, expected, value)
    if low is not None and (out < low or (out == low and not low_inclusive)):
        raise _fail(name, func, expected, value)
    if high is not None and (out > high or (out == high and not high_inclusive)):
        raise _fail(name, func, expected, value)
    return out


def check_int(
    value: Any,
    name: str,
    func: str,
    *,
    low: int | None = None,
    high: int | None = None,
    allow_none: bool = False,
) -> int | None:
    """Return ``value`` as an int inside ``[low, high]``, or raise InvalidInputError."""
    if value is None and allow_none:
        return None
    parts = []
    if low is not None:
        parts.append(f">= {low}")
    if high is not None:
        parts.append(f"<= {high}")
    expected = "an int" + (" " + " and ".join(parts) if parts else "")
    if allow_none:
        expected += " or None"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(name, func, expected, value)
    out = int(value)
    if (low is not None and out < low) or (high is not None and out > high):
        raise _fail(name, func, expected, value)
    return out


def check_choice(value: Any, name: str, func: str, choices) -> Any:
    """Return ``value`` if it is one of ``choices``, else raise InvalidInputError listing them."""
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise _fail(name, func, f"one of {listed}", value)
    return value


def _check_integral(raw: np.ndarray, name, func, dtype):
    """InvalidInputError when ``raw`` would be truncated by a cast to the integer ``dtype`` (NaN, inf, 1.5)."""
    if raw.dtype.kind != "f" or not raw.size:
        return
    finite = np.isfinite(raw)
    whole = np.where(finite, raw, 0.0)
    bad = ~finite | (whole != np.round(whole))
    if bad.any():
        first = tuple(int(x) for x in np.argwhere(bad)[0])
        raise InvalidInputError(
            f"The {name!r} parameter of {func} must hold integers. Found {int(bad.sum())} values that are not whole "
            f"finite numbers (first: {float(raw[first])!r} at index {first}); a cast to {np.dtype(dtype).name} would "
            f"silently truncate them."
        )


def check_array(
    value: Any,
    name: str,
    func: str,
    *,
    shape: tuple = None,
    dtype=np.float64,
    finite: bool = True,
    copy: bool = False,
) -> np.ndarray:
    """Convert ``value`` to an array of ``dtype`` and check its shape.

    ``shape`` entries that are ``None`` match any length; ``-1`` in the first place
    is not special. Raises InvalidInputError on a wrong shape, non-numeric data or
    non-finite values (when ``finite``).
    """
    try:
        raw = np.asarray(value)
        if raw.dtype.kind == "c" and np.dtype(dtype).kind in "iuf":
            raise InvalidInputError(f"The {name!r} parameter of {func} must be real numbers. Got complex values (a "
                                    f"cast would drop their imaginary parts).")
        if np.dtype(dtype).kind in "iu":
            _check_integral(raw, name, func, dtype)
        arr = raw.astype(dtype, copy=copy)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(
            f"The {name!r} parameter of {func} must be array-like of {np.dtype(dtype).name}. "
            f"Could not convert it: {exc}."
        ) from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise InvalidInputError(
                f"The {name!r} parameter of {func} must have shape {want}. Got shape {arr.shape} instead."
            )
    if finite and arr.dtype.kind == "f" and arr.size and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        first = tuple(int(x) for x in bad[0])
        raise InvalidInputError(
            f"The {name!r} parameter of {func} must be finite. Found {len(bad)} NaN or infinite "
            f"entries (first at index {first}); remove or repair them (particles, frames or samples) before analysis."
        )
    return arr


def check_rng(seed: Any, func: str) -> np.random.Generator:
    """Normalise ``seed`` (None, int or Generator) with numpy.random.default_rng."""
    if seed is None or isinstance(seed, np.random.Generator):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise _fail("seed", func, "None, an int >= 0 or a numpy.random.Generator", seed)
    return np.random.default_rng(int(seed))


def check_frames_selection(n_frames: int, func: str, *, start=None, stop=None, step=None, frames=None) -> np.ndarray:
    """Resolve ``start/stop/step`` or ``frames`` (not both) into an array of frame indices."""
    if frames is not None and any(x is not None for x in (start, stop, step)):
        raise InvalidInputError(
            f"{func} takes either 'frames' or 'start'/'stop'/'step', not both. Got frames={_fmt(frames)} "
            f"and start={start!r}, stop={stop!r}, step={step!r}."
        )
    if frames is not None:
        idx = np.asarray(frames)
        if idx.ndim != 1 or idx.dtype.kind not in "iu":
            raise _fail("frames", func, "a 1-D sequence of ints", frames)
        idx = np.where(idx < 0, idx + n_frames, idx)
        if idx.size and (idx.min() < 0 or idx.max() >= n_frames):
            raise InvalidInputError(
                f"The 'frames' parameter of {func} must index the {n_frames} frames available. Got {_fmt(frames)} instead."
            )
        return idx.astype(np.int64)
    if step is not None and (isinstance(step, bool) or not isinstance(step, numbers.Integral) or step == 0):
        raise _fail("step", func, "a non-zero int or None", step)
    return np.arange(n_frames)[slice(start, stop, step)]
