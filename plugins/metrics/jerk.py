"""Joint jerk from measured joint velocities (paper section V-C, Fig. 9)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams
from oacfw.robot import JERK_MAX

JOINTS = tuple(f"q{i}" for i in range(1, 8))


class JerkParams(PluginParams):
    sg_window_s: float = Field(0.051, gt=0.0, description="Savitzky-Golay window length [s] "
                               "(rounded to an odd number of samples)")
    sg_polyorder: int = Field(3, ge=2, le=7, description="Savitzky-Golay polynomial order [1]")
    window_s: float = Field(1.0, gt=0.0, description="window of the max-jerk profile [s]")


def sg_window_samples(window_s: float, dt: float, polyorder: int, n: int) -> int:
    """Odd SG window length in samples for ``window_s`` at period ``dt``, at most ``n``.

    Returns 0 when the trace is too short for a window longer than ``polyorder``.
    """
    w = int(round(window_s / dt))
    w = w if w % 2 else w + 1
    if w > n:
        w = n if n % 2 else n - 1
    return w if w > polyorder else 0


def joint_jerk(qd: np.ndarray, dt: float, window_s: float = 0.051,
               polyorder: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth measured joint velocities and differentiate them twice.

    ``scipy.signal.savgol_filter(qd, window, polyorder, axis=0)`` (mode ``interp``: the
    ends are the window's polynomial fit, no padding artefacts), then ``numpy.gradient``
    with spacing ``dt`` twice: second-order central differences inside, second-order
    one-sided differences (``edge_order=2``) at the ends.  The SG filter is symmetric
    (zero phase), so it does not move events in time; with polynomial order 3 it passes a
    cubic velocity unchanged.

    Args:
        qd: joint velocities, shape (T, n) [rad/s].
        dt: sample period [s].

    Returns:
        (smoothed qd [rad/s], acceleration [rad/s^2], jerk [rad/s^3]), each (T, n); NaN
        when the trace is too short for the filter.
    """
    from scipy.signal import savgol_filter  # imported lazily: scipy.signal costs ~0.6 s

    qd = np.asarray(qd, float)
    w = sg_window_samples(window_s, dt, polyorder, qd.shape[0])
    if w == 0 or qd.shape[0] < 3:
        nan = np.full(qd.shape, np.nan)
        return nan, nan.copy(), nan.copy()
    smooth = savgol_filter(qd, w, polyorder, axis=0, mode="interp")
    acc = np.gradient(smooth, dt, axis=0, edge_order=2)
    jerk = np.gradient(acc, dt, axis=0, edge_order=2)
    return smooth, acc, jerk


def _window_groups(t: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Window number of each sample and the index of each window's first sample."""
    b = np.floor((t - t[0]) / width + 1e-9).astype(np.int64)
    new = np.r_[True, b[1:] != b[:-1]]
    return np.cumsum(new) - 1, np.flatnonzero(new)


def window_max(t: np.ndarray, x: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Maximum of ``|x|`` in consecutive windows of ``width`` seconds from ``t[0]``.

    Args:
        t: times, shape (T,) increasing [s].
        x: values, shape (T, n).

    Returns:
        (window start times (W,) [s], maxima (W, n)); a window is ``[t0 + i width,
        t0 + (i+1) width)``.
    """
    if t.size == 0:
        return np.zeros(0), np.zeros((0,) + x.shape[1:])
    _, starts = _window_groups(t, width)
    first = np.floor((t[starts] - t[0]) / width + 1e-9)
    return t[0] + first * width, np.maximum.reduceat(np.abs(x), starts, axis=0)


class Jerk(Metric):
    """Joint jerk of the measured motion.

    Pipeline (:func:`joint_jerk`): measured ``qd`` -> Savitzky-Golay filter (window
    ``sg_window_s`` = 51 ms, i.e. 51 samples at 1 kHz, polynomial order 3; the paper does
    not give its values: 51 ms keeps motion content up to about 25 Hz and removes the
    step-to-step quantisation of a 1 kHz velocity signal, order 3 keeps cubic velocity
    profiles, i.e. linear jerk, exact) -> ``numpy.gradient`` twice -> jerk per joint.

    Scalars: overall peak ``max |jerk|`` and RMS (over all joints and steps), per joint
    ``jerk_peak_q<i>``/``jerk_rms_q<i>``, and the ratio of the peak to the Panda's jerk
    limit (:data:`oacfw.robot.JERK_MAX`, libfranka), per joint and the worst joint
    (``jerk_limit_ratio`` > 1 means the motion would violate the robot's limit).

    Series: ``qd_smooth``, ``qdd``, ``jerk`` (T, 7); ``jerk_window_max`` (T, 7): the max
    |jerk| of the ``window_s`` window each step falls in (the profile of Fig. 9).
    """

    name = "jerk"
    Params = JerkParams
    scalars = (
        ScalarSpec("jerk_peak", "rad/s^3", "lower", "max", "largest |jerk| of any joint"),
        ScalarSpec("jerk_rms", "rad/s^3", "lower", "mean", "RMS jerk over all joints"),
        ScalarSpec("jerk_limit_ratio", "1", "lower", "max",
                   "largest peak jerk / the Panda's jerk limit over the joints"),
        *(ScalarSpec(f"jerk_peak_{j}", "rad/s^3", "lower", "max", f"largest |jerk| of {j}")
          for j in JOINTS),
        *(ScalarSpec(f"jerk_rms_{j}", "rad/s^3", "lower", "mean", f"RMS jerk of {j}")
          for j in JOINTS),
        *(ScalarSpec(f"jerk_limit_ratio_{j}", "1", "lower", "max",
                     f"peak jerk of {j} / its limit") for j in JOINTS),
    )

    def compute(self, run) -> MetricOutput:
        tr, p = run.trace, self.params
        smooth, acc, jerk = joint_jerk(tr.qd, tr.dt, p.sg_window_s, p.sg_polyorder)
        out: dict[str, float] = {}
        nan = float("nan")
        if np.isfinite(jerk).all() and jerk.size:
            peak = np.abs(jerk).max(axis=0)
            rms = np.sqrt(np.mean(jerk**2, axis=0))
            ratio = peak / JERK_MAX
            out.update(jerk_peak=float(peak.max()), jerk_rms=float(np.sqrt(np.mean(jerk**2))),
                       jerk_limit_ratio=float(ratio.max()))
            for i, j in enumerate(JOINTS):
                out[f"jerk_peak_{j}"] = float(peak[i])
                out[f"jerk_rms_{j}"] = float(rms[i])
                out[f"jerk_limit_ratio_{j}"] = float(ratio[i])
            _, maxima = window_max(tr.t, jerk, p.window_s)
            per_step = maxima[_window_groups(tr.t, p.window_s)[0]]
        else:
            out = {s.name: nan for s in self.scalars}
            per_step = np.full(jerk.shape, np.nan)
        return MetricOutput(out, {"qd_smooth": smooth, "qdd": acc, "jerk": jerk,
                                  "jerk_window_max": per_step})


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Jerk)
