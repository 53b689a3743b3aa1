"""oacfw.testing: every installed plugin conforms; each deliberately broken one fails with
the message that says what to fix."""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest
from pydantic import Field

from oacfw.controller import Controller, QPController, QPControllerParams
from oacfw.errors import ConformanceError, ConformanceWarning
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.plant import Plant
from oacfw.testing import (check_controller, check_metric, check_plant, check_plugin,
                           check_scenario, parametrize_installed)
from oacfw.testing.probes import ProbeScenario
from oacfw.types import ControlOutput, ControlPoints, Diagnostics, RobotState


#: plugins that cannot run on their defaults (they need external hardware): only their class
#: and Params are checked here; their behaviour is tested where the hardware is provided
NEEDS_HARDWARE = {("plant", "franka"): "plant.robot_ip is required (a Panda or franky-sim); "
                  "tests/test_plant_franka.py runs the plant against franky-sim"}


#: plugins that need a peer to run: checked with one (the remote controller through the
#: wire, serving the baseline from another process)
WITH_PEER = {("controller", "remote"): {"command": [
    sys.executable, "-m", "oacfw.remote", "serve", "--controller", "baseline"]}}


@parametrize_installed()
def test_every_installed_plugin_conforms(kind, name):
    """New plugins are covered as soon as they are installed (a ConformanceWarning, e.g. a
    slow step on a busy machine, is allowed)."""
    if (kind, name) in NEEDS_HARDWARE:
        from oacfw.registry import default_registry
        from oacfw.testing.params import start

        report, _ = start(kind, default_registry().get(kind, name).cls, None)
        assert report.conforms and "params_documented" in report.passed, report
        pytest.skip(NEEDS_HARDWARE[kind, name])
    (report,) = check_plugin(name, kind, WITH_PEER.get((kind, name)))
    assert report.conforms and {"params_documented", "determinism"} <= set(report.passed)


# --- broken controllers --------------------------------------------------------------------
def _diag(k=0):
    return Diagnostics(ControlPoints.allocate(k))


class WrongShape(Controller):
    """Returns 6 joint velocities."""
    name = "wrong_shape"

    def step(self, state, obstacles, reference):
        return ControlOutput(np.zeros(6), _diag())


class NaNNearObstacles(QPController):
    """The main task, but NaN once an obstacle is seen."""
    name = "nan_near"

    def step(self, state, obstacles, reference):
        out = super().step(state, obstacles, reference)
        if obstacles.visible.any():
            out.qd[:] = np.nan
        return out


class FailingQP(QPController):
    """Its QP is never solved near an obstacle (NaN task): the safe stop every time."""
    name = "failing_qp"

    def avoid(self, ctx):
        if ctx.obstacles.visible.any():
            ctx.xd[:] = np.nan


class Unbounded(Controller):
    """Ignores eq. (2)."""
    name = "unbounded"

    def step(self, state, obstacles, reference):
        return ControlOutput(np.full(7, 3.0), _diag())


class ScalesTheTask(QPController):
    """Halves xd even with no obstacle: not the main task."""
    name = "scales_task"

    def avoid(self, ctx):
        ctx.xd *= 0.5


class GlobalRandom(QPController):
    """Random perturbation from the global numpy state near obstacles."""
    name = "global_random"

    def avoid(self, ctx):
        if ctx.obstacles.visible.any():
            ctx.xd += np.random.normal(0.0, 0.01, ctx.xd.shape)


class ForgetsToReset(QPController):
    """A step counter kept across episodes scales the task near obstacles."""
    name = "no_reset"

    def __init__(self, *a):
        super().__init__(*a)
        self.count = 0

    def avoid(self, ctx):
        self.count += 1
        if ctx.obstacles.visible.any():
            ctx.xd *= 1.0 / (1.0 + 1e-3 * self.count)


class WrongK(Controller):
    """Declares 2 control-point slots, reports 3."""
    name = "wrong_k"

    @property
    def max_control_points(self):
        return 2

    def step(self, state, obstacles, reference):
        return ControlOutput(np.zeros(7), _diag(3))


class ModifiesInput(Controller):
    """Writes into the measured state."""
    name = "modifies_input"

    def step(self, state, obstacles, reference):
        state.q[0] += 1e-3
        return ControlOutput(np.zeros(7), _diag())


class BadLink(QPController):
    """Reports a control point on a joint index the Panda does not have."""
    name = "bad_link"

    def n_control_points(self, n):
        return 1

    def avoid(self, ctx):
        if ctx.obstacles.visible.any():
            cp = ctx.control_points
            cp.link[0], cp.active[0], cp.direction[0] = 12, True, (1.0, 0.0, 0.0)


class NoDescription(QPControllerParams):
    gain: float = 0.5


class NoUnit(QPControllerParams):
    gain: float = Field(0.5, description="task velocity scale")


def _with(params, name):
    return type(name, (QPController,), {"name": name, "Params": params})


@pytest.mark.parametrize("cls, check, message", [
    (WrongShape, "shape", "of shape (6,); return a float array of shape (7,)"),
    (NaNNearObstacles, "shape", "is not finite"),
    (Unbounded, "eq2_bounds", "outside eq. (2)'s bounds"),
    (ScalesTheTask, "main_task", "differs from the main task's"),
    (GlobalRandom, "determinism", "two fresh instances with equal inputs give different"),
    (ForgetsToReset, "reset", "after reset() a used instance gives other commands"),
    (WrongK, "diagnostics", "but max_control_points = 2"),
    (ModifiesInput, "inputs_untouched", "modified its input state.q"),
    (BadLink, "diagnostics", "control_points.link [12] out of range"),
    (_with(NoDescription, "no_description"), "params_documented", "'gain' has no description"),
    (_with(NoUnit, "no_unit"), "params_documented", "states no unit"),
])
def test_a_broken_controller_fails_with_what_to_fix(cls, check, message):
    """Each of these defects shows from the first steps: 50-step episodes find it."""
    report = check_controller(cls, raise_on_failure=False, timing=False, duration=0.05)
    assert not report.conforms
    assert any(f.check == check and message in f.message for f in report.failures), report
    with pytest.raises(ConformanceError, match=check):
        check_controller(cls, timing=False, duration=0.05)


class _NeedsAnAddress(Controller):
    """Cannot run with its defaults (as the remote controller without a client)."""
    name = "needs_an_address"

    def __init__(self, params, robot, dt):
        from oacfw.errors import ParameterError

        raise ParameterError("controller needs_an_address",
                             [("controller.address", None, "set controller.address")])

    def step(self, state, obstacles, reference):  # (never reached)
        return ControlOutput(np.zeros(7), _diag())


class _WrongSignature(Controller):
    name = "wrong_signature"

    def __init__(self, params):  # (the interface passes params, robot, dt)
        pass

    def step(self, state, obstacles, reference):  # (never reached)
        return ControlOutput(np.zeros(7), _diag())


@pytest.mark.parametrize("cls, message", [
    (_NeedsAnAddress, "the plugin needs parameters its defaults do not give: check it with "
     "them (oacfw-plugins check needs_an_address -p KEY=VALUE"),
    (_WrongSignature, "the constructor must accept the interface's arguments"),
])
def test_a_constructor_that_fails_says_whether_parameters_or_the_interface_are_at_fault(
        cls, message):
    report = check_controller(cls, raise_on_failure=False, timing=False, duration=0.05)
    (failure,) = [f for f in report.failures if f.check == "construct"]
    assert message in failure.message, failure.message


class _Late(QPController):
    """The main task, until step ``after`` of an episode."""
    after = 0

    def reset(self, state, obstacles):
        super().reset(state, obstacles)
        self._k = 0

    def step(self, state, obstacles, reference):
        self._k += 1
        out = super().step(state, obstacles, reference)
        return self.late(out) if self._k > self.after else out


def _late(name, after, late):
    return type(name, (_Late,), {"name": name, "after": after, "late": late})


def _raise(self, out):
    raise ZeroDivisionError("float division by zero")


@pytest.mark.parametrize("cls, check, message", [
    (_late("late_nan", 300, lambda self, out: ControlOutput(out.qd * np.nan, out.diagnostics)),
     "shape", "ControlOutput.qd is not finite"),
    (_late("late_shape", 250, lambda self, out: ControlOutput(out.qd[:6], out.diagnostics)),
     "shape", "of shape (6,); return a float array of shape (7,)"),
    (_late("late_raise", 400, _raise), "step", "step() raised ZeroDivisionError"),
])
def test_a_controller_that_breaks_after_hundreds_of_steps_fails(cls, check, message):
    """Every probe scene is a whole episode (1 s at 1 kHz) checked on every step."""
    report = check_controller(cls, raise_on_failure=False, timing=False)
    (found,) = [f for f in report.failures if f.check == check]
    assert message in found.message
    assert f"step {cls.after}, t = {cls.after * 1e-3:.3f} s" in found.message, found.message
    assert "scene 'free space #1'" in found.message


def test_the_episodes_run_at_the_controllers_rate():
    """At 500 Hz a step is 2 ms: the break at step 450 is 0.9 s into the 1 s episode."""
    report = check_controller(_late("at_450", 450, _raise), dt=2e-3, timing=False,
                              raise_on_failure=False)
    assert "(scene 'free space #1', step 450, t = 0.900 s)" in report.failures[0].message


class Slow(QPController):
    """Sleeps 1.5 ms per step."""
    name = "slow"

    def avoid(self, ctx):
        time.sleep(1.5e-3)


def test_a_controller_that_always_falls_back_is_warned_about():
    report = check_controller(FailingQP, raise_on_failure=False, timing=False, duration=0.05)
    assert report.conforms  # the safe stop is within eq. (2)
    assert any(f.check == "fallbacks" and "fallback" in f.message for f in report.warnings)


def test_a_slow_controller_is_warned_about_not_failed():
    with pytest.warns(ConformanceWarning, match="median step misses the real-time deadline"):
        report = check_controller(Slow, duration=0.05)
    assert report.conforms and report.warnings[0].check == "step_time"


# --- broken scenarios ----------------------------------------------------------------------
class ObstacleLeavesItsSlot(ProbeScenario):
    name = "leaves_slot"

    def obstacles(self, t):
        obs = super().obstacles(t)
        if t > 0.3:
            obs.position, obs.velocity = obs.position[:1], obs.velocity[:1]
            obs.radius, obs.visible = obs.radius[:1], obs.visible[:1]
        return obs


class Unreachable(ProbeScenario):
    name = "unreachable"

    def reference(self, t):
        ref = super().reference(t)
        ref.position = np.array([1.5, 0.0, 0.5]) if t > 0.2 else self._hand
        return ref


class StartsInside(ProbeScenario):
    name = "starts_inside"

    def obstacles(self, t):
        obs = super().obstacles(t)
        obs.position[0] = self._hand
        return obs


class IgnoresTheSeed(ProbeScenario):
    name = "ignores_seed"

    def reset(self, rng):
        self._shift = np.random.default_rng().normal(0, 0.01, 3)  # not the rng given

    def obstacles(self, t):
        obs = super().obstacles(t)
        obs.position[0] += self._shift
        return obs


@pytest.mark.parametrize("cls, check, message", [
    (ObstacleLeavesItsSlot, "shape", "has shape (1, 3), expected (2, 3)"),
    (Unreachable, "feasibility", "is not reachable within the joint limits"),
    (StartsInside, "feasibility", "obstacle 0 starts inside the robot"),
    (IgnoresTheSeed, "determinism", "two instances reset with the same seed differ"),
])
def test_a_broken_scenario_fails_with_what_to_fix(cls, check, message):
    report = check_scenario(cls, raise_on_failure=False)
    assert any(f.check == check and message in f.message for f in report.failures), report


# --- broken metrics ------------------------------------------------------------------------
def _metric(name, scalars, compute):
    return type(name, (Metric,), {"name": name, "scalars": scalars, "compute": compute,
                                  "__doc__": "A broken metric."})


_X = (ScalarSpec("x", "m", "lower", description="x"),)


@pytest.mark.parametrize("cls, check, message", [
    (_metric("no_unit", (ScalarSpec("x", "", "lower"),),
             lambda self, run: MetricOutput({"x": 1.0})), "declaration", "declares no unit"),
    (_metric("bad_direction", (ScalarSpec("x", "m", "smaller"),),
             lambda self, run: MetricOutput({"x": 1.0})), "declaration", "direction 'smaller'"),
    (_metric("undeclared", _X, lambda self, run: MetricOutput({"x": 1.0, "y": 2.0})),
     "recorded_trace", "undeclared scalars ['y']"),
    (_metric("crashes_without_points", _X,
             lambda self, run: MetricOutput({"x": float(run.trace.cp_dist.min())})),
     "recorded_trace", "with no obstacle and no control points (K = 0, N = 0)"),
    (_metric("infinite", _X, lambda self, run: MetricOutput({"x": np.inf})),
     "recorded_trace", "is infinite; return NaN when undefined"),
    (_metric("short_series", _X, lambda self, run: MetricOutput({"x": 0.0}, {"s": np.zeros(3)})),
     "recorded_trace", "series 's'"),
])
def test_a_broken_metric_fails_with_what_to_fix(cls, check, message):
    report = check_metric(cls, raise_on_failure=False)
    assert any(f.check == check and message in f.message for f in report.failures), report


# --- broken plants -------------------------------------------------------------------------
class _Integrator(Plant):
    """q += dt * qd (scale), t from a step counter (clock)."""
    name = "integrator"
    scale, clock = 1.0, 1.0

    def reset(self, q0, obstacles):
        self._q, self._k = np.array(q0, float), 0
        return RobotState(0.0, self._q.copy(), np.zeros(7))

    def step(self, qd, obstacles):
        self._q = self._q + self.dt * self.scale * qd
        self._k += 1
        return RobotState(self._k * self.dt * self.clock, self._q.copy(), qd.copy())


@pytest.mark.parametrize("attrs, check, message", [
    ({"scale": 0.0}, "tracking", "the plant must execute the joint velocity command"),
    ({"clock": 0.5}, "shape", "t advances by dt per step"),
])
def test_a_broken_plant_fails_with_what_to_fix(attrs, check, message):
    cls = type("Broken", (_Integrator,), attrs)
    report = check_plant(cls, raise_on_failure=False)
    assert any(f.check == check and message in f.message for f in report.failures), report
    assert check_plant(_Integrator).conforms  # the same plant, unbroken


def test_checks_accept_registered_names_and_params(registry):
    report = check_controller("baseline", {"mu": 0.01}, timing=False, duration=0.05)
    assert report.conforms and report.name == "baseline"


def test_the_guide_states_the_checkers_episode_and_comparison_lengths():
    from pathlib import Path

    from oacfw.testing.controllers import COMPARE_S
    from oacfw.testing.scenes import EPISODE_S

    guide = (Path(__file__).parent.parent / "docs" / "plugins.md").read_text()
    flat = " ".join(guide.split())
    assert f"closed-loop episode of {EPISODE_S:g} s" in flat
    assert f"duration={EPISODE_S})`: {round(EPISODE_S / 1e-3)} steps" in flat
    assert f"over each episode's first {COMPARE_S:g} s" in flat
