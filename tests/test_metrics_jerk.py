"""Jerk metric: SG smoothing + double numpy.gradient against analytic profiles."""

from __future__ import annotations

import numpy as np
import pytest
from oac_synthetic import make_trace, run_of

from oacfw.robot import JERK_MAX
from oacfw_plugins.metrics.jerk import Jerk, joint_jerk, sg_window_samples, window_max

DT = 1e-3


def test_cubic_velocity_gives_exact_linear_jerk():
    # qd = c0 + c1 t + c2 t^2 + c3 t^3 -> jerk = 2 c2 + 6 c3 t.  SG of order 3 passes a
    # cubic unchanged and second-order central differences are exact on it up to rounding
    # (the h^2 v'''/6 term of the first gradient is constant and vanishes in the second).
    t = np.arange(3000) * DT
    c = np.array([[0.1, 0.5, -0.3, 0.2], [0.0, -0.2, 0.4, -0.1]])
    qd = np.stack([ci[0] + ci[1] * t + ci[2] * t**2 + ci[3] * t**3 for ci in c], axis=1)
    _, acc, jerk = joint_jerk(qd, DT)
    expected = np.stack([2 * ci[2] + 6 * ci[3] * t for ci in c], axis=1)
    # tolerance: 1e-6 rad/s^3 absolute in the interior, 1e-3 at the two ends where the
    # one-sided second-order differences leave an O(h c3) error.
    assert np.max(np.abs(jerk[2:-2] - expected[2:-2])) < 1e-6
    assert np.max(np.abs(jerk - expected)) < 1e-3
    expected_acc = np.stack([ci[1] + 2 * ci[2] * t + 3 * ci[3] * t**2 for ci in c], axis=1)
    assert np.max(np.abs(acc[1:-1] - expected_acc[1:-1])) < 1e-5


def test_quintic_minimum_jerk_profile_within_tolerance():
    # minimum-jerk rest-to-rest motion of amplitude A over D seconds:
    # qd = A/D (30 s^2 - 60 s^3 + 30 s^4), s = t/D -> jerk = A/D^3 (60 - 360 s + 360 s^2)
    A, D = 1.0, 2.0
    t = np.arange(int(D / DT) + 1) * DT
    s = t / D
    qd = (A / D * (30 * s**2 - 60 * s**3 + 30 * s**4))[:, None]
    _, _, jerk = joint_jerk(qd, DT)
    expected = A / D**3 * (60 - 360 * s + 360 * s**2)
    # Away from the ends (half a window + 2 gradient stencils, 27 samples) the SG fit of
    # order 3 leaves an O(d4v/dt4 (window/2)^2) error: measured 7.5e-6, asserted < 1e-4
    # rad/s^3.  Within half a window of the ends the polynomial fit of mode "interp" is
    # one-sided: measured 0.022, asserted < 0.075 rad/s^3 (1 % of the 7.5 rad/s^3 peak).
    assert np.max(np.abs(jerk[27:-27, 0] - expected[27:-27])) < 1e-4
    assert np.max(np.abs(jerk[:, 0] - expected)) < 0.075
    assert np.argmax(np.abs(jerk[:, 0])) in (0, len(t) - 1)


def test_smoothing_does_not_shift_a_step():
    t = np.arange(2000) * DT
    t0 = 1.0005  # between samples 1000 and 1001
    qd = np.where(t > t0, 0.2, 0.0)[:, None] * np.ones(7)
    smooth, acc, jerk = joint_jerk(qd, DT)
    k_half = np.flatnonzero(smooth[:, 0] >= 0.1)[0]
    assert abs(t[k_half] - t0) <= DT  # half-height crossing at the step
    assert abs(t[np.argmax(acc[:, 0])] - t0) <= DT  # acceleration pulse centred on it
    # jerk is antisymmetric about the step: its positive and negative lobes are mirrored
    kp, kn = np.argmax(jerk[:, 0]), np.argmin(jerk[:, 0])
    assert abs((t[kp] + t[kn]) / 2 - t0) <= DT
    assert jerk[kp, 0] == pytest.approx(-jerk[kn, 0], rel=1e-6)


def test_window_length_rounding():
    assert sg_window_samples(0.051, 1e-3, 3, 10_000) == 51
    assert sg_window_samples(0.05, 1e-3, 3, 10_000) == 51  # made odd
    assert sg_window_samples(0.051, 1e-3, 3, 20) == 19  # capped by a short trace
    assert sg_window_samples(0.051, 1e-3, 3, 4) == 0  # too short for order 3


def test_window_max():
    t = np.arange(2500) * DT
    x = np.zeros((2500, 2))
    x[10, 0], x[1500, 1], x[2400, 0] = 3.0, -5.0, 1.0
    starts, m = window_max(t, x, 1.0)
    np.testing.assert_allclose(starts, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(m, [[3, 0], [0, 5], [1, 0]])


def test_metric_scalars_and_series():
    T = 3000
    t = np.arange(T) * DT
    qd = np.zeros((T, 7))
    qd[:, 5] = 0.3 * t**3  # jerk 1.8 t on joint 6
    qd[:, 1] = -0.1 * t**2  # jerk -0.2 on joint 2
    out = Jerk().compute(run_of(make_trace(T, DT, qd=qd)))
    s = out.scalars
    assert s["jerk_peak_q6"] == pytest.approx(1.8 * t[-1], rel=1e-3)
    assert s["jerk_peak_q2"] == pytest.approx(0.2, rel=1e-3)
    assert s["jerk_peak_q1"] < 1e-9
    assert s["jerk_peak"] == pytest.approx(s["jerk_peak_q6"])
    assert s["jerk_rms_q2"] == pytest.approx(0.2, rel=1e-3)
    rms6 = np.sqrt(np.mean((1.8 * t) ** 2))
    assert s["jerk_rms_q6"] == pytest.approx(rms6, rel=1e-3)
    assert s["jerk_rms"] == pytest.approx(np.sqrt((rms6**2 + 0.2**2) / 7), rel=1e-3)
    assert s["jerk_limit_ratio_q6"] == pytest.approx(s["jerk_peak_q6"] / JERK_MAX[5])
    assert s["jerk_limit_ratio"] == pytest.approx(max(s["jerk_peak_q6"] / JERK_MAX[5],
                                                       0.2 / JERK_MAX[1]))
    wm = out.series["jerk_window_max"]
    assert wm.shape == (T, 7)
    # window 2 (t in [2, 3)) of joint 6 peaks at its last sample
    assert wm[2500, 5] == pytest.approx(1.8 * t[-1], rel=1e-3)
    assert wm[500, 5] == pytest.approx(1.8 * t[999], rel=1e-3)
    assert set(s) == {sp.name for sp in Jerk.scalars}


def test_too_short_trace_gives_nan_filtered_jerk_but_still_checks_commands():
    out = Jerk().compute(run_of(make_trace(3, DT)))
    assert all(np.isnan(v) for k, v in out.scalars.items() if k.startswith("jerk"))
    assert out.scalars["cmd_would_abort"] == 0 and out.scalars["cmd_jerk_limit_ratio"] == 0


def _sg_coefficients(window: int, order: int) -> np.ndarray:
    """Savitzky-Golay smoothing weights from their definition (a least-squares polynomial
    fit of the window, evaluated at its centre), with numpy only: the reference for
    scipy's filter."""
    x = np.arange(window) - window // 2
    A = np.vander(x, order + 1, increasing=True)
    return np.linalg.pinv(A)[0]  # row of the constant term


def test_sg_stage_attenuates_a_sinusoid_as_its_window_and_order_dictate():
    # A 20 Hz velocity sinusoid is changed by the filter: the interior output is
    # H(w) sin(w t) with H the filter's gain, and two central differences multiply it by
    # -(sin(w h) / h)^2.  H is computed from the definition of SG weights, not by scipy.
    f, T = 20.0, 3000
    t = np.arange(T) * DT
    w = 2 * np.pi * f
    qd = np.sin(w * t)[:, None]
    smooth, _, jerk = joint_jerk(qd, DT, 0.051, 3)
    h = _sg_coefficients(51, 3)
    k = np.arange(51) - 25
    gain = float(np.sum(h * np.cos(w * k * DT)))
    assert 0.3 < gain < 0.9  # the filter acts: not a polynomial it passes unchanged
    inner = slice(60, T - 60)
    np.testing.assert_allclose(smooth[inner, 0], gain * qd[inner, 0], atol=1e-9)
    expected = -gain * (np.sin(w * DT) / DT) ** 2 * qd[inner, 0]
    np.testing.assert_allclose(jerk[inner, 0], expected, atol=1e-6 * w**2)
    # another window or order gives a gain that the tolerance above tells apart
    for win, order in ((41, 3), (61, 3), (51, 5)):
        other = float(np.sum(_sg_coefficients(win, order) * np.cos(w * (np.arange(win) - win // 2) * DT)))
        assert abs(other - gain) > 0.02


def test_paper_pipeline_on_a_unit_velocity_step_peaks_at_the_hand_computed_jerk():
    # the SG-smoothed step is the running sum of the weights; second-order central
    # differences twice (written out here) give the jerk; its peak is 1.19e4 rad/s^3 at
    # 51 ms, the number that makes the paper's "far above the limits" filter-dependent
    T = 400
    qd = (np.arange(T) >= 200).astype(float)[:, None]
    _, _, jerk = joint_jerk(qd, DT, 0.051, 3)
    h = _sg_coefficients(51, 3)
    smooth = np.zeros(T)
    for i in range(T):  # output i sees inputs i-25 .. i+25
        lo, hi = max(0, i - 25), min(T, i + 26)
        if lo == i - 25 and hi == i + 26:
            smooth[i] = float(h @ qd[lo:hi, 0])
    acc = (smooth[2:] - smooth[:-2]) / (2 * DT)
    ref = (acc[2:] - acc[:-2]) / (2 * DT)  # jerk at samples 2 .. T-3
    inner = slice(30, T - 30)
    np.testing.assert_allclose(jerk[inner, 0], ref[inner.start - 2:inner.stop - 2], rtol=1e-9,
                               atol=1e-6)
    assert np.abs(jerk[:, 0]).max() == pytest.approx(np.abs(ref[28:-28]).max(), rel=1e-9)
    assert np.abs(jerk[:, 0]).max() == pytest.approx(1.19e4, rel=0.01)
    # a shorter window is a much larger peak: the window is a choice the numbers hinge on
    _, _, short = joint_jerk(qd, DT, 0.021, 3)
    assert np.abs(short).max() > 2 * np.abs(jerk).max()  # 2.8e4 at 21 ms


def test_the_metrics_default_filter_is_the_documented_51_ms_cubic():
    """``Jerk()`` with its defaults (docs/fidelity.md item 5: "51 ms with order 3") on a
    unit velocity step: the peak of the SG weights' (numpy, from their definition) running
    sum differenced twice, 1.19e4 rad/s^3, and another window or order is told apart."""
    T = 400
    qd = np.zeros((T, 7))
    qd[200:, 3] = 1.0
    peak = Jerk().compute(run_of(make_trace(T, DT, qd=qd))).scalars["jerk_peak_q4"]

    def hand_peak(window, order):
        h, half = _sg_coefficients(window, order), window // 2
        smooth = np.array([h @ qd[i - half:i + half + 1, 3] for i in range(half, T - half)])
        acc = (smooth[2:] - smooth[:-2]) / (2 * DT)
        return np.abs((acc[2:] - acc[:-2]) / (2 * DT)).max()

    assert peak == pytest.approx(hand_peak(51, 3), rel=1e-9)
    assert peak == pytest.approx(1.19e4, rel=0.01)
    for window, order in ((49, 3), (53, 3), (51, 5)):
        assert abs(hand_peak(window, order) - peak) > 0.01 * peak, (window, order)
