r"""Stress-strain curves from simulation logs and the stress overshoot."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..analysis.base import as_source, select_frames
from .._validation import check_array, check_choice, check_float, check_int
from ..errors import GelnetWarning, InvalidInputError
from ._kinematics import resolve_strain

__all__ = ["shear_stress", "Overshoot", "stress_overshoot", "overshoot_strain", "mark_overshoot", "PRESSURE_TENSOR_KEY"]

#: HOOMD-blue's logged pressure tensor, 6 components [xx, xy, xz, yy, yz, zz].
PRESSURE_TENSOR_KEY = "md/compute/ThermodynamicQuantities/pressure_tensor"
_SCALAR_STRESS_KEYS = ("gelnet/shear_stress", "shear_stress", "stress")
_COMPONENTS = {"xy": 1, "xz": 2, "yz": 4}
_SMOOTHING = ("savgol", "median", "none")


def shear_stress(
    trajectory,
    *,
    key: str | None = None,
    component: str = "xy",
    start=None,
    stop=None,
    step=None,
    frames=None,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    open_options: dict | None = None,
):
    r"""Shear stress versus accumulated strain from a trajectory's log (or a table).

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory, or pandas.DataFrame
        A GSD file (or Trajectory) whose frames log the stress, e.g. HOOMD-blue's
        ``log/md/compute/ThermodynamicQuantities/pressure_tensor`` (6 components
        ``[xx, xy, xz, yy, yz, zz]``) or gelnet's engines' ``log/gelnet/shear_stress``;
        or a DataFrame with columns ``strain`` and ``stress`` (returned cleaned).
    key : str, optional
        Log quantity (without ``log/``). A 6-component value is a pressure tensor and
        gives :math:`\sigma_{ab} = -P_{ab}`; a scalar is taken as the shear stress
        itself. Default: the pressure tensor if logged, else the first of
        ``gelnet/shear_stress``, ``shear_stress``, ``stress``.
    component : {"xy", "xz", "yz"}
        Shear component of the pressure tensor (xy: flow x, gradient y).
    start, stop, step, frames :
        Frame selection.
    strain, strain_key, shear_rate :
        Strain source (see :func:`gelnet.yielding.accumulated_strain`); the
        reported strain is the accumulated strain of each frame (not relative).

    Returns
    -------
    pandas.DataFrame
        Columns frame, strain, stress.

    Notes
    -----
    The sign: a pressure tensor is minus the stress, so a sample sheared with
    positive rate in xy has positive :math:`\sigma_{xy} = -P_{xy}`.
    """
    import pandas as pd

    func = "shear_stress"
    check_choice(component, "component", func, tuple(_COMPONENTS))
    if type(trajectory).__module__.startswith("pandas"):
        df = trajectory
        for col in ("strain", "stress"):
            if col not in df.columns:
                raise InvalidInputError(
                    f"The DataFrame given to {func} must have columns 'strain' and 'stress'. Got {list(df.columns)}."
                )
        out = pd.DataFrame({"frame": df["frame"] if "frame" in df.columns else np.arange(len(df)),
                            "strain": df["strain"].to_numpy(float), "stress": df["stress"].to_numpy(float)})
        return out.reset_index(drop=True)
    src = as_source(trajectory, func, open_options=open_options)
    try:
        log = src.read_log_full()
        if log is None:
            raise InvalidInputError(
                f"{func} reads the stress from a trajectory's log; a sequence of Frames has none. Pass a DataFrame "
                "with columns strain and stress, or the GSD file."
            )
        idx = select_frames(len(src), func, start=start, stop=stop, step=step, frames=frames)
        if key is None:
            for k in (PRESSURE_TENSOR_KEY,) + _SCALAR_STRESS_KEYS:
                if k in log.columns:
                    key = k
                    break
            else:
                raise InvalidInputError(
                    f"{func} found no stress in the log (looked for {PRESSURE_TENSOR_KEY!r} and "
                    f"{list(_SCALAR_STRESS_KEYS)}). Logged: {sorted(log.columns)}. Pass key=."
                )
        elif key not in log.columns:
            raise InvalidInputError(
                f"The 'key' parameter of {func} names {key!r}, which the trajectory does not log. Logged: {sorted(log.columns)}."
            )
        col = log[key].to_numpy()[idx]
        values = np.empty(len(idx))
        for n, v in enumerate(col):
            a = np.asarray(v, dtype=np.float64).ravel()
            if a.size == 6:
                values[n] = -a[_COMPONENTS[component]]
            elif a.size == 1:
                values[n] = a[0]
            else:
                raise InvalidInputError(
                    f"The log quantity {key!r} read by {func} has {a.size} components; expected 1 (a shear stress) or 6 "
                    "(a pressure tensor [xx, xy, xz, yy, yz, zz])."
                )
        gam = resolve_strain(src, idx, strain, strain_key, shear_rate, func)
    finally:
        src.close()
    return pd.DataFrame({"frame": idx, "strain": gam, "stress": values})


@dataclass(frozen=True, eq=False)
class Overshoot:
    """The stress overshoot of a stress-strain curve.

    Attributes
    ----------
    found : bool
        False when no maximum passes the drop criterion (strain and stress are then NaN).
    strain : float
        Strain at the overshoot (the local maximum of the smoothed curve).
    stress : float
        Smoothed stress there.
    raw_stress : float
        Unsmoothed stress at that sample.
    index : int
        Sample index (-1 if not found).
    drop : float
        Drop after the peak, as a fraction of the smoothed curve's range.
    smoothed : (n,) float64
        The smoothed curve.
    window_points : int
        Smoothing window in samples.
    startup_index : int
        Sample index of the maximum set aside as a start-up transient (-1 if none).
    startup_strain : float
        Its strain (NaN if none).
    """

    found: bool
    strain: float
    stress: float
    raw_stress: float
    index: int
    drop: float
    smoothed: np.ndarray
    window_points: int
    startup_index: int = -1
    startup_strain: float = float("nan")


def stress_overshoot(  # over 120 lines: half is the docstring (the overshoot rule and the start-up transient)
    strain,
    stress=None,
    *,
    window: float | None = None,
    smoothing: str = "savgol",
    polyorder: int = 2,
    min_drop: float = 0.05,
    startup: float | str = "auto",
) -> Overshoot:
    r"""Find the stress overshoot: the first maximum of the smoothed curve followed by a real drop.

    1. **Smoothing** over a window given in strain units (converted to an odd number
       of samples with the median strain spacing): ``"savgol"`` (Savitzky-Golay,
       polynomial order ``polyorder``; keeps the peak height and position better than
       a running mean), ``"median"`` (running median; robust to spikes), or ``"none"``.
       Default window: 1/20 of the strain range.
    2. **Peak**: the first interior local maximum m of the smoothed curve s whose
       following drop -- from s[m] down to the minimum of s after m and before s next
       exceeds s[m] -- is at least ``min_drop`` times the range ``max(s) - min(s)``
       (on a flat top, its middle sample).
       Noise bumps on the rising elastic branch fail this test because their drop is
       measured against the whole curve's range, not against their own height.
    3. **Start-up transient**: when the shear is switched on, the first frames can carry
       a stress spike (kinetic and viscous stress before the flow profile is set up)
       that decays before the elastic rise. With ``startup="auto"`` the first
       qualifying maximum is set aside as such a transient when it lies within the
       first 5 % of the strain range *and* the curve rises again, from the valley after
       it, by at least ``min_drop`` of the range to a later qualifying maximum (the
       elastic overshoot). A number ignores every maximum below that strain; ``0``
       turns the rule off. The maximum set aside is reported in ``startup_index`` and
       ``startup_strain``.

    Parameters
    ----------
    strain : (n,) array_like, or a DataFrame with columns strain and stress
        Non-decreasing strain.
    stress : (n,) array_like
    window : float, optional
        Smoothing window in strain units.
    smoothing : {"savgol", "median", "none"}
    polyorder : int
        Savitzky-Golay polynomial order (< window points).
    min_drop : float
        Required drop after the peak, fraction of the smoothed range (default 5 %).
    startup : "auto" or float
        Start-up transient rule (step 3): "auto", or a strain below which maxima are
        ignored (0: none).

    Returns
    -------
    Overshoot

    Warns
    -----
    GelnetWarning
        When no maximum passes the criterion (monotonic curves, or a run stopped before
        the drop); the result has ``found=False``.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.linspace(0, 2, 401)
    >>> s = g * np.exp(1 - g / 0.5) / 0.5 + 0.3 * (1 - np.exp(-g))
    >>> round(stress_overshoot(g, s).strain, 2)
    0.55
    """
    func = "stress_overshoot"
    if stress is None and type(strain).__module__.startswith("pandas"):
        strain, stress = strain["strain"].to_numpy(float), strain["stress"].to_numpy(float)
    x = check_array(strain, "strain", func, shape=(None,))
    y = check_array(stress, "stress", func, shape=(len(x),))
    check_choice(smoothing, "smoothing", func, _SMOOTHING)
    polyorder = check_int(polyorder, "polyorder", func, low=0)
    min_drop = check_float(min_drop, "min_drop", func, low=0.0, high=1.0)
    if len(x) < 3:
        raise InvalidInputError(f"{func} needs at least 3 samples. Got {len(x)}.")
    if np.any(np.diff(x) < 0):
        raise InvalidInputError(f"The 'strain' parameter of {func} must be non-decreasing (sort the curve by strain first).")
    span = float(x[-1] - x[0])
    if span <= 0:
        raise InvalidInputError(f"The 'strain' parameter of {func} spans no range.")
    window = span / 20.0 if window is None else check_float(window, "window", func, low=0.0, low_inclusive=False)
    if window > span:
        raise InvalidInputError(f"The 'window' parameter of {func} ({window:g}) is wider than the curve's strain range "
                                f"({span:g}): the smoothing would fit one polynomial to the whole curve. Use a window of "
                                f"a few percent of the range (default range / 20).")
    dx = float(np.median(np.diff(x)))
    npts = int(round(window / dx)) if dx > 0 else 1
    npts = max(1, min(npts, len(x)))
    if npts % 2 == 0:
        npts = npts - 1 if npts == len(x) else npts + 1
    if smoothing == "savgol" and npts > polyorder + 1:
        from scipy.signal import savgol_filter

        s = savgol_filter(y, npts, polyorder, mode="interp")
    elif smoothing == "median" and npts > 1:
        from scipy.ndimage import median_filter

        s = median_filter(y, size=npts, mode="nearest")
    else:
        s = y.copy()
    rng = float(s.max() - s.min())
    scale = float(np.max(np.abs(y))) if len(y) else 0.0
    if rng <= 1e-12 * scale:
        rng = 0.0  # a flat curve: what is left is the smoothing's round-off, no peak (found=False below)
    need = min_drop * rng
    auto = isinstance(startup, str)
    if auto:
        check_choice(startup, "startup", func, ("auto",))
    else:
        startup = check_float(startup, "startup", func, low=0.0)
    peaks = []  # (index, drop) of every qualifying maximum, in order
    m = np.flatnonzero((s[1:-1] >= s[:-2]) & (s[1:-1] > s[2:])) + 1
    for k in m:
        after = s[k + 1 :]
        above = np.flatnonzero(after > s[k])
        seg = after if len(above) == 0 else after[: above[0]]
        if len(seg) == 0:
            continue
        d = s[k] - seg.min()
        if rng > 0 and d >= need and d > 0 and (auto or x[k] - x[0] >= startup):
            peaks.append((int(k), float(d)))
    skipped = -1
    if auto and len(peaks) >= 2 and x[peaks[0][0]] - x[0] <= 0.05 * span:
        first = peaks[0][0]
        later = [p for p in peaks[1:] if s[p[0]] - s[first:p[0] + 1].min() >= need]
        if later:
            skipped = peaks[0][0]
            peaks = later
    if peaks:
        k, d = peaks[0]
        left = k
        while left > 0 and s[left - 1] == s[k]:  # flat top (running medians make them): take its middle
            left -= 1
        k = (left + k) // 2
        return Overshoot(True, float(x[k]), float(s[k]), float(y[k]), int(k), d / rng, s, npts, skipped,
                         float(x[skipped]) if skipped >= 0 else float("nan"))
    warnings.warn(
        f"{func} found no maximum followed by a drop of at least {min_drop:.0%} of the stress range; the curve may be "
        "monotonic or end before the drop. Returning found=False.",
        GelnetWarning,
        stacklevel=2,
    )
    return Overshoot(False, float("nan"), float("nan"), float("nan"), -1, 0.0, s, npts, skipped,
                     float(x[skipped]) if skipped >= 0 else float("nan"))


def overshoot_strain(strain, stress=None, **options) -> float:
    """Strain at the stress overshoot (NaN, with a warning, if none): ``stress_overshoot(...).strain``.

    Use it to mark the overshoot on every curve of a figure (:func:`mark_overshoot`).
    """
    return stress_overshoot(strain, stress, **options).strain


def mark_overshoot(ax, strain: float, **line_options):
    """Draw the overshoot as a dashed black vertical line on a matplotlib Axes (the paper's Fig. 4 style).

    Returns the Line2D; does nothing and returns None for a NaN strain.
    """
    if strain is None or not np.isfinite(strain):
        return None
    opts = dict(color="k", linestyle="--", linewidth=1.0, zorder=0)
    opts.update(line_options)
    return ax.axvline(float(strain), **opts)
