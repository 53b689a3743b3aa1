"""Joint jerk (paper section V-C, Fig. 9) and the commanded-motion limit checks of a Panda.

Two views of "is this motion within the Panda's jerk limits", which do not agree (see
docs/fidelity.md, item 5):

* the paper's pipeline on the *measured* velocity (Savitzky-Golay, then two gradients):
  ``jerk_*`` scalars, whose size depends on the filter window (a documented choice);
* the robot's own test on the *commanded* velocity (finite differences at the command
  rate against libfranka's limits, no filter): ``cmd_*`` scalars, from
  :mod:`oacfw_plugins.metrics._commanded`.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams
from oacfw.robot import JERK_MAX
from oacfw_plugins.metrics._commanded import check_commands

JOINTS = tuple(f"q{i}" for i in range(1, 8))


class JerkParams(PluginParams):
    sg_window_s: float = Field(0.051, gt=0.0, description="Savitzky-Golay window length [s] "
                               "(rounded to an odd number of samples); the paper gives none, "
                               "51 ms is oacfw's choice, see docs/fidelity.md item 5")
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


def joint_jerk_direct(q: np.ndarray, dt: float, window_s: float = 0.051,
                      polyorder: int = 3) -> np.ndarray:
    """Jerk as the third derivative of the Savitzky-Golay fit of the *positions*.

    ``scipy.signal.savgol_filter(q, window, polyorder, deriv=3, delta=dt, axis=0)``: one
    least-squares cubic per window, differentiated analytically, instead of the paper's two
    finite-difference gradients of a smoothed velocity (which amplify what the filter lets
    through).  A comparison, not the paper's metric.

    Args:
        q: joint positions, shape (T, n) [rad].

    Returns:
        jerk (T, n) [rad/s^3]; NaN when the trace is too short.
    """
    from scipy.signal import savgol_filter

    q = np.asarray(q, float)
    w = sg_window_samples(window_s, dt, polyorder, q.shape[0])
    if w == 0 or polyorder < 3:
        return np.full(q.shape, np.nan)
    return savgol_filter(q, w, polyorder, deriv=3, delta=dt, axis=0, mode="interp")


#: SG windows [s] of the sensitivity study (docs/fidelity.md item 5, the Fig. 9 companion).
SENSITIVITY_WINDOWS = (0.011, 0.021, 0.051, 0.101, 0.201)


def window_sensitivity(qd: np.ndarray, q: np.ndarray, dt: float,
                       windows: tuple[float, ...] = SENSITIVITY_WINDOWS,
                       polyorder: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Worst-joint peak-jerk / limit ratio for each SG window, by both pipelines.

    Returns:
        (paper pipeline :func:`joint_jerk` on ``qd``, :func:`joint_jerk_direct` on ``q``),
        each (W,) [1], one value per window of ``windows`` [s].
    """
    def worst(jerk):
        return float((np.abs(jerk).max(axis=0) / JERK_MAX).max())

    paper = [worst(joint_jerk(qd, dt, w, polyorder)[2]) for w in windows]
    direct = [worst(joint_jerk_direct(q, dt, w, polyorder)) for w in windows]
    return np.array(paper), np.array(direct)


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
    (``jerk_limit_ratio``).  The window decides its size: a unit velocity step gives a
    peak of about 1.2e4 rad/s^3 at 51 ms and grows as the window shrinks, so a ratio above 1
    says "jerky under this filter", not "the robot would have stopped".

    Commanded-motion checks (:func:`~oacfw_plugins.metrics._commanded.check_commands`, on
    ``qd_cmd``, no filter): ``cmd_acc_limit_ratio``, ``cmd_jerk_limit_ratio``,
    ``cmd_vel_limit_ratio`` (worst |value| / limit), ``cmd_acc_violations``,
    ``cmd_jerk_violations``, ``cmd_vel_violations``, ``cmd_position_violations`` (steps
    with a joint over its limit), ``cmd_would_abort`` (1 if any, else 0) and
    ``cmd_time_to_abort`` (time of the first violating command [s]; the run's length if
    none): what a real Panda would have done with this command stream.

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
        ScalarSpec("cmd_acc_limit_ratio", "1", "lower", "max",
                   "worst commanded acceleration / the Panda's limit (finite differences)"),
        ScalarSpec("cmd_jerk_limit_ratio", "1", "lower", "max",
                   "worst commanded jerk / the Panda's limit (finite differences)"),
        ScalarSpec("cmd_vel_limit_ratio", "1", "lower", "max",
                   "worst commanded velocity / the Panda's limit"),
        ScalarSpec("cmd_acc_violations", "steps", "lower", "mean",
                   "commands over the acceleration limit"),
        ScalarSpec("cmd_jerk_violations", "steps", "lower", "mean",
                   "commands over the jerk limit"),
        ScalarSpec("cmd_vel_violations", "steps", "lower", "mean",
                   "commands over the velocity limit"),
        ScalarSpec("cmd_position_violations", "steps", "lower", "mean",
                   "commands that would cross a position limit"),
        ScalarSpec("cmd_would_abort", "1", "lower", "max",
                   "1 if a real Panda would have stopped this command stream"),
        ScalarSpec("cmd_time_to_abort", "s", "higher", "mean",
                   "time of the first command a Panda would reject (run length if none)"),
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
            out = {s.name: nan for s in self.scalars if s.name.startswith("jerk")}
            per_step = np.full(jerk.shape, np.nan)
        robot = run.robot
        chk = check_commands(tr.qd_cmd, tr.q, tr.dt, robot.qd_max, robot.q_lower,
                             robot.q_upper)
        end = float(tr.t[-1] + tr.dt) if len(tr) else 0.0
        out.update(
            cmd_acc_limit_ratio=chk.acc_ratio, cmd_jerk_limit_ratio=chk.jerk_ratio,
            cmd_vel_limit_ratio=chk.vel_ratio, cmd_acc_violations=float(chk.acc_violations),
            cmd_jerk_violations=float(chk.jerk_violations),
            cmd_vel_violations=float(chk.vel_violations),
            cmd_position_violations=float(chk.position_violations),
            cmd_would_abort=float(chk.first_violation >= 0),
            cmd_time_to_abort=float(tr.t[chk.first_violation]) if chk.first_violation >= 0
            else end)
        return MetricOutput(out, {"qd_smooth": smooth, "qdd": acc, "jerk": jerk,
                                  "jerk_window_max": per_step, "cmd_qdd": chk.acc,
                                  "cmd_jerk": chk.jerk})


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Jerk)
