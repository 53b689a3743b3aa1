"""The Franka command filter never writes a command outside libfranka's joint limits.

Checked the way libfranka checks a joint-velocity stream: the written velocities and their
finite differences at 1 kHz (acceleration, jerk; the stream starts and ends at rest) and
their integral (the commanded position).  Adversarial targets come from hypothesis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from franka_sim import assert_stream_within_limits
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oacfw.robot import RobotModel
from oacfw_plugins.plants._franka_filter import (
    PANDA_A_MAX,
    PANDA_J_MAX,
    PANDA_V_MAX,
    CommandFilter,
    JointLimits,
)

N_CYCLES = 1500  # per example; 80 examples -> 1.2e5 commands
_model = RobotModel()
Q_MIN, Q_MAX = _model.q_lower.copy(), _model.q_upper.copy()
COUNT = {"commands": 0}


def check_stream(q0: np.ndarray, v: np.ndarray, limits: JointLimits, dt: float = 1e-3):
    """Assert the limits on a written stream ``v`` (S, 7) starting at rest at ``q0``: its
    velocity, acceleration and jerk, and its integral (the commanded position)."""
    assert_stream_within_limits(v, limits, dt)
    q = q0 + np.cumsum(v, axis=0) * dt
    assert np.all(q >= Q_MIN) and np.all(q <= Q_MAX), (q.min(axis=0) - Q_MIN, Q_MAX - q.max(axis=0))
    COUNT["commands"] += len(v)


def run_filter(f: CommandFilter, targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Feed ``targets`` (S, 7), then stop and ramp down to rest; the written stream."""
    f.start(q0)
    out = [f(row) for row in targets.tolist()]
    f.stop()
    for _ in range(3000):
        if f.at_rest:
            break
        out.append(f([0.0] * 7))
    assert f.at_rest, "the ramp-down did not reach rest within 3 s"
    return np.array(out)


def _q0(draw) -> np.ndarray:
    near = draw(st.sampled_from(["mid", "lower", "upper"]))
    u = np.array([draw(st.floats(0.0, 1.0)) for _ in range(7)])
    if near == "mid":
        return Q_MIN + 0.2 * (Q_MAX - Q_MIN) + 0.6 * u * (Q_MAX - Q_MIN)
    m = 0.011 + 0.05 * u  # just inside the 0.01 rad margin
    return Q_MIN + m if near == "lower" else Q_MAX - m


@st.composite
def adversarial(draw):
    """(q0, targets (N_CYCLES, 7)): steps, NaN/inf, huge values, oscillation, 100 Hz
    staircase, or a push into the nearest limits."""
    kind = draw(st.sampled_from(["steps", "nonfinite", "huge", "oscillation",
                                 "staircase", "push"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    q0 = _q0(draw)
    n = N_CYCLES
    if kind == "steps":
        k = rng.integers(1, 20)
        edges = np.sort(rng.integers(0, n, k))
        levels = rng.uniform(-5, 5, (k + 1, 7))
        t = levels[np.searchsorted(edges, np.arange(n), side="right")]
    elif kind == "nonfinite":
        t = rng.uniform(-3, 3, (n, 7))
        t[rng.integers(0, n), rng.integers(0, 7)] = rng.choice([np.nan, np.inf, -np.inf])
    elif kind == "huge":
        t = rng.choice([-1e300, 1e300, 1e6, -1e6], (n, 7))
    elif kind == "oscillation":
        period = rng.integers(1, 6)
        sign = np.where((np.arange(n) // period) % 2 == 0, 1.0, -1.0)
        t = sign[:, None] * rng.uniform(0.5, 10, 7)
    elif kind == "staircase":  # a 100 Hz controller held for 10 cycles
        t = np.repeat(rng.uniform(-2.6, 2.6, (n // 10, 7)), 10, axis=0)
    else:  # push: full speed towards the nearer limit of each joint
        mid = 0.5 * (Q_MIN + Q_MAX)
        t = np.tile(np.where(q0 > mid, 10.0, -10.0), (n, 1))
    return kind, q0, t


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case=adversarial(), scale=st.sampled_from([1.0, 0.5, 0.1]))
def test_filter_output_never_exceeds_the_joint_limits(case, scale):
    kind, q0, targets = case
    limits = JointLimits.panda(Q_MIN, Q_MAX, speed_scale=scale)
    f = CommandFilter(limits, position_margin=0.01, ramp_in_s=0.1)
    v = run_filter(f, targets, q0)
    check_stream(q0, v, limits)
    assert v[-1].tolist() == [0.0] * 7


def test_property_tests_wrote_at_least_1e5_commands():
    """Runs after the property test in this module (pytest keeps file order)."""
    assert COUNT["commands"] >= 100_000, COUNT


def test_limits_are_libfrankas_published_panda_values_with_its_margins():
    lim = JointLimits.panda(Q_MIN, Q_MAX)
    assert lim.v_max[0] == pytest.approx(2.175 - 1e-3 - 3e-3 * 15.0)
    assert lim.a_max[1] == pytest.approx(7.5 - 1e-3)
    assert lim.j_max[6] == pytest.approx(10000.0 - 1e-3)
    half = JointLimits.panda(Q_MIN, Q_MAX, speed_scale=0.5)
    assert half.v_max[4] == pytest.approx(0.5 * lim.v_max[4])
    assert (PANDA_V_MAX[0], PANDA_A_MAX[0], PANDA_J_MAX[0]) == (2.175, 15.0, 7500.0)
    # the position limits the model carries are the Panda's published ones
    assert Q_MAX[3] == pytest.approx(-0.0698) and Q_MIN[5] == pytest.approx(-0.0175)
    with pytest.raises(ValueError, match="speed_scale"):
        JointLimits.panda(Q_MIN, Q_MAX, speed_scale=0.0)


def test_filter_tracks_a_feasible_target_and_ramps_in_smoothly():
    lim = JointLimits.panda(Q_MIN, Q_MAX)
    f = CommandFilter(lim, ramp_in_s=0.1)
    q0 = 0.5 * (Q_MIN + Q_MAX)
    f.start(q0)
    target = [0.3, -0.2, 0.1, 0.0, 0.25, -0.1, 0.4]
    out = np.array([f(target) for _ in range(400)])
    assert np.allclose(out[-1], target, atol=1e-9)  # reached, no steady-state error
    # the ramp-in: after 50 ms the command is still below the target on every moving joint
    assert np.all(np.abs(out[49]) < np.abs(target) + 1e-12)
    assert np.abs(out[49]).sum() < 0.8 * np.abs(target).sum()


def test_nonfinite_target_latches_a_ramp_down_to_rest():
    lim = JointLimits.panda(Q_MIN, Q_MAX)
    f = CommandFilter(lim)
    q0 = 0.5 * (Q_MIN + Q_MAX)
    f.start(q0)
    out = [f([1.0] * 7) for _ in range(300)]
    out.append(f([math.nan] + [1.0] * 6))
    assert f.stopping
    out += [f([1.0] * 7) for _ in range(600)]  # later finite targets are ignored
    assert f.at_rest
    check_stream(q0, np.array(out), lim)


def test_margin_that_leaves_no_room_is_refused():
    with pytest.raises(ValueError, match="position_margin"):
        CommandFilter(JointLimits.panda(Q_MIN, Q_MAX), position_margin=2.0)
