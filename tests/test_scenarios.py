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
    refs = [sc.reference(t) for t in ts]
    pos = np.array([r.position for r in refs])
    vel = np.array([r.linear_velocity for r in refs])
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
