"""The CSM3 reference (issue 20): the peak estimator's own error on a sine, the stored P2 /
Newmark series (``benchmarks/validation/reference/``: converged in space and time), and our
coarse run against it.

The series were made by ``csm3_p2_newmark.py`` (scikit-fem, the optional ``reference`` extra);
these tests only read them.
"""

import sys

import numpy as np
import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks" / "validation"))
sys.path.insert(0, str(ROOT / "benchmarks" / "validation" / "reference"))
import csm3_problem  # noqa: E402
import peaks  # noqa: E402
import study  # noqa: E402

REF = ROOT / "benchmarks" / "validation" / "reference"


def test_peak_estimator_error_on_a_sine():
    """On the paper's swing (1.0995 Hz, 65.16 mm) sampled every 1 ms (our probe rate) the
    estimator's own errors are below 1e-8 in frequency and 1e-10 in amplitude, and they fall
    at least like Δt² when the sampling is refined (parabolic vertex)."""
    e4, e2, e1 = (peaks.sine_error(dt) for dt in (4e-3, 2e-3, 1e-3))
    assert abs(e1["frequency"]) < 1e-8 and abs(e1["amplitude"]) < 1e-10
    assert abs(e1["mean"]) < 1e-12
    for key in ("frequency", "amplitude"):
        assert abs(e2[key]) < abs(e4[key]) / 4 and abs(e1[key]) < abs(e2[key]) / 4
    # Over three periods the same.
    e = peaks.sine_error(1e-3, periods=3)
    assert abs(e["frequency"]) < 1e-8 and abs(e["amplitude"]) < 1e-10


def test_swing_window_and_companion():
    """The window spans the stated whole periods from the chosen minimum; the companion
    series shares it; too short a series gives NaN."""
    t = np.arange(0.0, 5.0, 1e-3)
    w = 2 * np.pi * 1.1 * t
    uy = -0.064 + 0.065 * np.cos(w)
    ux = -0.014 * (1 - np.cos(w))
    s = peaks.swing(t, uy, periods=2, first=1)
    assert s.periods == 2 and s.t_first == pytest.approx(1.5 / 1.1, rel=1e-6)
    assert s.t_last == pytest.approx(3.5 / 1.1, rel=1e-6)
    x = peaks.companion(t, ux, s)
    assert (x.t_first, x.t_last) == (s.t_first, s.t_last)
    assert x.amplitude == pytest.approx(0.014, rel=1e-8)
    assert np.isnan(peaks.swing(t[:800], uy[:800]).frequency)
    with pytest.raises(ValueError):
        peaks.extrema(t, uy, "peak")


def stored(nx: int, ny: int, dt: float, clamp: str = "arc") -> dict:
    return study.measure(*study.load(REF / f"csm3_p2_{nx}x{ny}_dt{dt:g}_{clamp}.csv"))


def test_stored_reference_converges_in_space_and_time():
    """The stored P2 series (first period): refining the mesh 35 × 2 → 70 × 4 → 140 × 8 changes
    the amplitude by 0.40 % then 0.095 % and the frequency by 0.23 % then 0.05 % (second order:
    each change at least 3 × smaller); halving Δt from 1 ms to 0.5 ms changes the amplitude by
    under 0.05 %, while the first-period frequency jitters by up to 0.15 % with Δt (higher
    modes at the sampled minima, docs/validation.md §8); ``study.reference`` is 140 × 8 at
    1 ms, and 280 × 16 confirms it."""
    a, b, c = (stored(nx, ny, 0.002) for nx, ny in ((35, 2), (70, 4), (140, 8)))
    for key in ("uy_amplitude", "frequency"):
        first, second = abs(b[key] / a[key] - 1.0), abs(c[key] / b[key] - 1.0)
        assert second < first / 3.0 and second <= 1e-3
    assert abs(c["frequency"] / b["frequency"] - 1.0) <= 6e-4
    dt1, dt05 = stored(70, 4, 0.001), stored(70, 4, 0.0005)
    assert abs(dt05["uy_amplitude"] / dt1["uy_amplitude"] - 1.0) <= 5e-4
    spread = [stored(70, 4, dt)["frequency"] for dt in (0.004, 0.002, 0.001, 0.0005)]
    assert (max(spread) - min(spread)) / min(spread) <= 1.5e-3
    ref = study.reference()
    assert (ref["nx"], ref["ny"], ref["dt"], ref["clamp"]) == (140, 8, 0.001, "arc")
    # 280 × 16 at 1 ms: the reference's mesh error (+0.024 %, −0.015 %), second order in the
    # amplitude (70 × 4 → 140 × 8 changed it by 0.095 %), well inside the ±0.1 % it is given
    coarse, fine = stored(70, 4, 0.001), stored(280, 16, 0.001)
    for key in ("uy_amplitude", "frequency"):
        assert abs(fine[key] / ref[key] - 1.0) <= 3e-4
    gain = abs(ref["uy_amplitude"] / coarse["uy_amplitude"] - 1.0) / abs(
        fine["uy_amplitude"] / ref["uy_amplitude"] - 1.0)
    assert 3.0 <= gain <= 5.0  # 2^p with p ≈ 2
    # The paper lies outside the reference's uncertainty: −0.52 % and −0.47 %.
    assert ref["uy_amplitude"] / csm3_problem.PAPER["uy_amplitude"] - 1.0 < -0.004
    assert ref["frequency"] / csm3_problem.PAPER["frequency"] - 1.0 < -0.003


def test_coarse_edge_run_against_the_reference(cpu):
    """Our edge strain on 70 × 4 against the stored reference, with the measured errors
    (−1.90 % amplitude, +1.00 % frequency) and the reference's ±0.1 % as the tolerance; nearer
    the reference's amplitude than the paper's (−2.41 %)."""
    ref = study.reference()
    r = csm3_problem.run(csm3_problem.Config(70, 4, "edge"), cpu)
    assert not r["failure"]
    amplitude = r["uy_amplitude"] / ref["uy_amplitude"] - 1.0
    frequency = r["frequency"] / ref["frequency"] - 1.0
    assert -0.020 <= amplitude <= -0.018 and 0.009 <= frequency <= 0.011
    assert abs(amplitude) < abs(r["uy_amplitude_error"])
