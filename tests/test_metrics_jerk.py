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


def test_too_short_trace_gives_nan():
    out = Jerk().compute(run_of(make_trace(3, DT)))
    assert all(np.isnan(v) for v in out.scalars.values())
