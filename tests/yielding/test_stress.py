"""Stress from GSD logs; the overshoot of noisy synthetic curves with a known peak."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import GelnetWarning, InvalidInputError
from gelnet.yielding import mark_overshoot, overshoot_strain, shear_stress, stress_overshoot


def curve(g, gp=0.3, plateau=0.4):
    """Overshoot at ~gp then decay to a plateau (smooth, known)."""
    return (g / gp) * np.exp(1 - g / gp) + plateau * (1 - np.exp(-g / gp))


def true_peak(gp=0.3, plateau=0.4):
    g = np.linspace(0, 3, 300001)
    return g[np.argmax(curve(g, gp, plateau))]


@pytest.mark.parametrize("smoothing", ["savgol", "median"])
@pytest.mark.parametrize("noise", [0.0, 0.03, 0.08])
def test_overshoot_of_noisy_curves(rng, smoothing, noise):
    g = np.linspace(0, 3, 1201)
    s = curve(g) + rng.normal(0, noise, size=g.size)
    res = stress_overshoot(g, s, window=0.15, smoothing=smoothing)
    assert res.found
    gstar = true_peak()
    # tolerance: the smoothing window's resolution plus the noise's shift of a flat-topped maximum
    assert abs(res.strain - gstar) < 0.02 + 1.5 * noise
    assert res.stress == pytest.approx(curve(np.array(gstar)), abs=0.02 + 2 * noise)
    assert overshoot_strain(g, s, window=0.15, smoothing=smoothing) == res.strain


def test_noise_bumps_before_the_peak_are_not_the_overshoot(rng):
    g = np.linspace(0, 2, 801)
    s = curve(g, gp=0.6) + 0.04 * np.sin(2 * np.pi * g / 0.05)  # ripples, each dropping below its own height
    res = stress_overshoot(g, s, window=0.1)
    assert abs(res.strain - true_peak(gp=0.6)) < 0.05


def test_monotonic_curve_warns_and_flags():
    g = np.linspace(0, 1, 101)
    with pytest.warns(GelnetWarning, match="no maximum"):
        res = stress_overshoot(g, 1 - np.exp(-g))
    assert not res.found and np.isnan(res.strain)
    with pytest.raises(InvalidInputError, match="non-decreasing"):
        stress_overshoot(g[::-1], g)
    with pytest.raises(InvalidInputError, match="'smoothing'"):
        stress_overshoot(g, g, smoothing="lowess")


def test_shear_stress_from_gsd_pressure_tensor(tmp_path, rng):
    box = gelnet.Box.cube(10)
    gam = np.linspace(0, 1.2, 7)
    frames = [gelnet.Frame(rng.random((5, 3)) * 10 - 5, 0.5, box.sheared(g - np.rint(g)), strain=g) for g in gam]
    P = rng.normal(size=(7, 6))
    path = tmp_path / "log.gsd"
    gelnet.io.write_gsd(path, frames, log=[{"md/compute/ThermodynamicQuantities/pressure_tensor": p} for p in P])
    df = shear_stress(str(path))
    np.testing.assert_allclose(df["stress"], -P[:, 1])
    np.testing.assert_allclose(df["strain"], gam)
    np.testing.assert_allclose(shear_stress(str(path), component="yz")["stress"], -P[:, 4])
    np.testing.assert_allclose(shear_stress(str(path), frames=[1, 3])["stress"], -P[[1, 3], 1])
    with pytest.raises(InvalidInputError, match="does not log"):
        shear_stress(str(path), key="nope")
    # a scalar stress log, and a DataFrame
    path2 = tmp_path / "log2.gsd"
    gelnet.io.write_gsd(path2, frames, log=[{"gelnet/shear_stress": np.array([v])} for v in P[:, 0]])
    np.testing.assert_allclose(shear_stress(str(path2))["stress"], P[:, 0])
    import pandas as pd

    t = shear_stress(pd.DataFrame({"strain": gam, "stress": P[:, 2]}))
    assert list(t.columns) == ["frame", "strain", "stress"]


def test_mark_overshoot():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    line = mark_overshoot(ax, 0.3)
    assert line.get_xdata()[0] == 0.3 and line.get_linestyle() == "--"
    assert mark_overshoot(ax, float("nan")) is None
    plt.close(fig)


def _startup_curve(g, spike=3.0, peak=0.4):
    """Elastic rise to an overshoot near ``peak`` and a plateau, plus a start-up spike decaying over the first frames."""
    elastic = (g / peak) * np.exp(1 - g / peak) + 0.3 * (1 - np.exp(-g))
    return elastic + spike * np.exp(-g / 0.03) * (g > 0)


@pytest.mark.parametrize("spike", [3.0, 6.0])
def test_startup_transient_is_not_the_overshoot(rng, spike):
    # coarse frames (the case: the spike sits in the first frame, too few samples to smooth it away)
    g = np.linspace(0, 3, 61)
    s = _startup_curve(g, spike=spike) + 0.005 * rng.standard_normal(len(g))
    naive = stress_overshoot(g, s, startup=0)
    assert naive.strain <= 0.1
    res = stress_overshoot(g, s)
    # the analytic overshoot of the elastic part: (1/p)(1 - g/p) e^(1-g/p) + 0.3 e^-g = 0
    from scipy.optimize import brentq

    p = 0.4
    want = brentq(lambda x: (1 - x / p) * np.exp(1 - x / p) / p + 0.3 * np.exp(-x), 0.3, 0.6)
    # two frame spacings: with noise 0.005 on a peak of curvature -1/p^2 the sampled maximum sits one frame off the
    # frame nearest the analytic peak for 3 % of seeds (measured on 2,000; never two frames off)
    assert res.found and abs(res.strain - want) <= 0.1 + 1e-9
    assert 0 < res.startup_strain <= 0.1 and res.startup_index >= 1


def test_startup_rule_keeps_an_early_real_overshoot():
    # no start-up spike: the elastic overshoot inside the first 5 % of the range is kept (no later rise)
    g = np.linspace(0, 10, 2001)
    s = (g / 0.3) * np.exp(1 - g / 0.3) + 0.3 * (1 - np.exp(-g))
    res = stress_overshoot(g, s, smoothing="none")
    assert res.found and abs(res.strain - 0.3) < 0.05 and res.startup_index == -1


def test_explicit_startup_strain():
    g = np.linspace(0, 3, 601)
    s = _startup_curve(g)
    res = stress_overshoot(g, s, smoothing="none", startup=0.2)
    assert 0.3 < res.strain < 0.6
    with pytest.raises(ValueError, match="startup"):
        stress_overshoot(g, s, startup="first")


def test_flat_curve_has_no_overshoot_and_window_is_checked():
    from gelnet.errors import GelnetWarning, InvalidInputError

    g = np.linspace(0, 2, 101)
    with pytest.warns(GelnetWarning, match="found no maximum"):
        assert not stress_overshoot(g, np.ones(101)).found  # savgol round-off (1e-16) is no peak
    with pytest.raises(InvalidInputError, match="wider than the curve's strain range"):
        stress_overshoot(g, np.sin(g), window=1e9)
