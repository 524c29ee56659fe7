"""energy.png for long runs: 10⁵ frames drawn as min/max bands per pixel column, the running mean
of the total over its band, the drift of the total written out."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from warp_fvm.io.plots import drift, energy_figure, envelope, moving_mean  # noqa: E402


def _series(n, drift_rate=1e-4):
    t = np.arange(n) * 1e-3
    kinetic = 0.5 + 0.5 * np.sin(2 * np.pi * 3.1 * t)
    elastic = 1.0 - kinetic + 0.01 * np.sin(2 * np.pi * 47 * t)
    return {"time": t, "kinetic": kinetic, "elastic": elastic, "gravity": np.zeros(n),
            "external_work": np.zeros(n), "total": kinetic + elastic + drift_rate * t}


def test_envelope_keeps_the_extremes():
    t = np.arange(1000.0)
    y = np.sin(t)
    assert envelope(t, y, 500) is None  # short enough to draw as it is
    tc, lo, hi, mean = envelope(t, y, 100)
    assert len(tc) == 100 and lo.min() == y.min() and hi.max() == y.max()
    assert (lo <= mean).all() and (mean <= hi).all() and np.all(np.diff(tc) > 0)
    np.testing.assert_allclose(moving_mean(np.arange(10.0), 3)[1:-1], np.arange(1.0, 9.0))


def test_long_series_stay_readable():
    from matplotlib.collections import PolyCollection

    series = _series(100_000)
    fig = energy_figure(series)
    top, bottom = fig.axes[:2]
    width_px = fig.get_figwidth() * fig.dpi
    for ax in (top, bottom):  # no line holds more points than the plot has pixel columns
        assert all(len(line.get_xdata()) <= width_px for line in ax.get_lines())
        assert any(isinstance(c, PolyCollection) for c in ax.collections)  # the bands
    (running,) = [line for line in bottom.get_lines()
                  if line.get_label() == "running mean of total"]
    band = max(c.get_zorder() for c in bottom.collections)
    assert running.get_zorder() > band and running.get_zorder() > max(
        line.get_zorder() for line in bottom.get_lines() if line is not running)
    # The running mean converges: at the end it sits at the middle of the drifting band.
    t, total = series["time"], series["total"]
    np.testing.assert_allclose(running.get_ydata()[-1], total.mean(), rtol=1e-3)
    (text,) = [a.get_text() for a in bottom.texts if "drift" in a.get_text()]
    change, span = drift(t, total)
    assert change == pytest.approx(1e-4 * 0.9 * span, rel=0.05)
    assert f"{change:+.3g} J over {span:.4g} s" in text
    fig.savefig(__import__("io").BytesIO(), format="png")  # draws


def test_short_series_are_drawn_as_lines():
    fig = energy_figure(_series(300))
    top = fig.axes[0]
    assert not top.collections and all(len(line.get_xdata()) == 300
                                       for line in top.get_lines())
