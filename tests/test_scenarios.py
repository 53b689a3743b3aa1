"""SRDO and DRDO follow section IV-B of the paper."""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.errors import ParameterError
from oacfw.params import validate_params


def _make(registry, name, **params):
    cls = registry.get("scenario", name).cls
    return cls(validate_params(cls.Params, params, "scenario", name))


def test_srdo_obstacle_crosses_at_015_m_per_s_after_the_delay(registry):
    sc = _make(registry, "srdo")
    np.testing.assert_allclose(sc.obstacles(0.0).position[0], [0.0, -0.5, 0.6])
    np.testing.assert_allclose(sc.obstacles(1.0).position[0], [0.0, -0.5, 0.6])
    np.testing.assert_allclose(sc.obstacles(3.0).position[0], [0.0, -0.5 + 0.3, 0.6])
    np.testing.assert_allclose(sc.obstacles(3.0).velocity[0], [0.0, 0.15, 0.0])
    np.testing.assert_allclose(sc.obstacles(5.0).position[0], [0.0, 0.1, 0.6], atol=1e-12)
    np.testing.assert_allclose(sc.obstacles(9.0).position[0], [0.0, 0.1, 0.6])  # holds
    np.testing.assert_allclose(sc.obstacles(9.0).velocity[0], 0.0)
    ref = sc.reference(2.0)
    np.testing.assert_allclose(ref.position, [0.4, 0.0, 0.45])
    np.testing.assert_allclose(ref.linear_velocity, 0.0)


def test_srdo_vanish_and_unknown_velocity_options(registry):
    sc = _make(registry, "srdo", after_end="vanish", velocity_known=False)
    assert sc.obstacles(4.0).visible[0] and not sc.obstacles(6.0).visible[0]
    assert np.isnan(sc.obstacles(3.0).velocity).all()
    back = _make(registry, "srdo", after_end="return")
    np.testing.assert_allclose(back.obstacles(7.0).position[0], [0.0, -0.2, 0.6], atol=1e-12)


def test_drdo_reference_is_a_ccw_circle_at_up_to_03_m_per_s(registry):
    sc = _make(registry, "drdo")
    ts = np.arange(0.0, 10.0, 0.01)
    # the scenario reuses its output object (oacfw.types ownership rule): copy what is kept
    pos = np.array([sc.reference(t).position.copy() for t in ts])
    vel = np.array([sc.reference(t).linear_velocity.copy() for t in ts])
    centre = np.array([0.5, 0.0, 0.25])
    np.testing.assert_allclose(np.linalg.norm(pos - centre, axis=1), 0.25, atol=1e-12)
    np.testing.assert_allclose(pos[:, 2], 0.25)
    np.testing.assert_allclose(pos[0], [0.5, -0.25, 0.25], atol=1e-12)
    speed = np.linalg.norm(vel, axis=1)
    assert speed.max() == pytest.approx(0.3, abs=1e-12) and speed[0] == 0.0
    assert np.all(speed[ts >= 1.0] == pytest.approx(0.3))
    # counter-clockwise seen from +z: (p - c) x v has positive z
    assert np.all(np.cross(pos - centre, vel)[1:, 2] > 0)
    # the feed-forward velocity is the derivative of the reference position
    np.testing.assert_allclose(np.gradient(pos, ts, axis=0)[1:-1], vel[1:-1], atol=2e-4)
    np.testing.assert_allclose(sc.obstacles(2.0).position[0], [0.45, -0.35, 0.45])


def test_initial_configuration_puts_the_ee_on_the_reference(registry, robot):
    for name in ("srdo", "drdo"):
        sc = _make(registry, name)
        q0 = sc.initial_configuration(robot)
        robot.update(q0)
        np.testing.assert_allclose(robot.ee_position(), sc.reference(0.0).position, atol=1e-7)
        np.testing.assert_allclose(robot.ee_rotation()[:, 2], [0, 0, -1], atol=1e-6)


def test_no_obstacle_option_gives_an_empty_set(registry):
    sc = _make(registry, "drdo", obstacle_enabled=False)
    assert sc.n_obstacles == 0 and sc.obstacles(3.0).count == 0


def test_bad_scenario_parameter_names_field_value_and_bounds(registry):
    with pytest.raises(ParameterError) as exc:
        _make(registry, "drdo", circle_radius=-0.1)
    msg = str(exc.value)
    assert "scenario.circle_radius=-0.1" in msg and "> 0" in msg
    with pytest.raises(ParameterError, match="scenario.task_space='joint'"):
        _make(registry, "srdo", task_space="joint")


def _drdo_closed_form(t, p):
    """DRDO's reference at ``t`` from the docstring's formula, in numpy."""
    w, T = p.speed / p.circle_radius, p.ramp_time
    if T > 0 and t < T:
        u = t / T
        theta, rate = w * T * (u**3 - 0.5 * u**4), w * (3 * u**2 - 2 * u**3)
    else:
        theta, rate = w * (t - 0.5 * T), w
    sign = -1.0 if p.clockwise else 1.0
    theta, rate, r = p.start_angle + sign * theta, sign * rate, p.circle_radius
    pos = np.array(p.circle_center) + np.array([r * np.cos(theta), r * np.sin(theta), 0.0])
    vel = np.array([-r * np.sin(theta) * rate, r * np.cos(theta) * rate, 0.0])
    return pos, vel


@pytest.mark.parametrize("params", [{}, {"clockwise": True, "ramp_time": 0.0},
                                    {"ramp_time": 2.5, "circle_radius": 0.1}])
def test_drdo_reference_equals_the_closed_form_at_chosen_times(registry, params):
    sc = _make(registry, "drdo", **params)
    for t in (0.0, 0.2, 0.5, 0.999, 1.0, 2.4, 2.5, 3.7, 9.999):
        ref = sc.reference(t)
        pos, vel = _drdo_closed_form(t, sc.params)
        np.testing.assert_allclose(ref.position, pos, rtol=0, atol=1e-15, err_msg=str(t))
        np.testing.assert_allclose(ref.linear_velocity, vel, rtol=0, atol=1e-15, err_msg=str(t))
        np.testing.assert_array_equal(ref.angular_velocity, 0.0)
        assert ref.rotation is sc.rotation and ref.space == "position"


def _linear_closed_form(t, p):
    """Position, velocity and visibility of the linear obstacle law, in numpy."""
    a, b = np.array(p.obstacle_start), np.array(p.obstacle_end)
    travel = np.linalg.norm(b - a) / p.obstacle_speed
    u = (b - a) / np.linalg.norm(b - a)
    s = t - p.obstacle_delay
    if s <= 0:
        pos, vel, vis = a, np.zeros(3), True
    elif s < travel:
        pos, vel, vis = a + u * p.obstacle_speed * s, u * p.obstacle_speed, True
    elif p.after_end == "return":
        back = min(s - travel, travel)
        pos = b - u * p.obstacle_speed * back
        vel = -u * p.obstacle_speed if s - travel < travel else np.zeros(3)
        vis = True
    else:
        pos, vel, vis = b, np.zeros(3), p.after_end == "hold"
    if not p.velocity_known:
        vel = np.full(3, np.nan)
    return pos, vel, vis


@pytest.mark.parametrize("params", [{}, {"after_end": "return"}, {"after_end": "vanish"},
                                    {"velocity_known": False, "obstacle_radius": 0.05}])
def test_obstacle_buffer_reuse_never_leaks_a_previous_phase(registry, params):
    """Times visited out of order: each call overwrites every field of the reused object."""
    sc = _make(registry, "srdo", **params)
    first = sc.obstacles(0.0)
    for t in (3.0, 9.5, 0.5, 6.0, 2.0, 7.0, 12.0, 1.0, 4.99, 5.01, 3.0):
        obs = sc.obstacles(t)
        assert obs is first  # the documented reuse: callers copy what they keep
        pos, vel, vis = _linear_closed_form(t, sc.params)
        np.testing.assert_allclose(obs.position[0], pos, rtol=0, atol=1e-15, err_msg=str(t))
        np.testing.assert_allclose(obs.velocity[0], vel, rtol=0, atol=1e-15, err_msg=str(t))
        assert obs.visible.tolist() == [vis] and obs.radius.tolist() == [sc.params.obstacle_radius]
