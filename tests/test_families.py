"""Seeded scenario families: deterministic per seed, varied across seeds, always feasible,
versioned in every result."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oacfw.distance import DistanceQuery, SelfDistance
from oacfw.errors import ScenarioSamplingError
from oacfw.params import validate_params
from oacfw.results import RunResult
from oacfw.robot import RobotModel
from oacfw.runner import run
from oacfw_plugins.scenarios._paths import Circle, Waypoints, min_jerk

FAMILIES = ("approach", "crossing", "pick_place")


def _sample(registry, name, seed, **params):
    cls = registry.get("scenario", name).cls
    sc = cls(validate_params(cls.Params, params, "scenario", name))
    sc.reset(np.random.default_rng(seed))
    return sc


def _signature(sc) -> np.ndarray:
    """Reference and ground-truth obstacles at 50 instants, flattened."""
    ts = np.linspace(0.0, sc.duration, 50)
    rows = []
    for t in ts:
        rows.append(sc.reference(t).position.copy())
        obs = sc.obstacles(t)
        rows.extend([*obs.position.copy(), obs.radius.copy()])
    return np.concatenate([np.ravel(r) for r in rows])


@pytest.mark.parametrize("name", FAMILIES)
def test_same_seed_gives_the_same_scenario_and_seeds_differ(registry, name):
    a, b = _sample(registry, name, 7), _sample(registry, name, 7)
    assert a.instance == b.instance
    np.testing.assert_array_equal(_signature(a), _signature(b))
    np.testing.assert_array_equal(a.initial_configuration(None), b.initial_configuration(None))
    sigs = [_signature(_sample(registry, name, s)) for s in range(4)]
    for i in range(4):
        for j in range(i + 1, 4):
            assert sigs[i].shape != sigs[j].shape or not np.allclose(sigs[i], sigs[j])


def _check_feasible(sc, robot):
    """Independent of the sampler's own rollout: IK along the reference stays inside the
    joint limits, q0 puts the EE on the reference, and every obstacle starts clear of the
    robot (coal distance) and stays above the floor."""
    p = sc.params
    q0 = sc.initial_configuration(robot)
    assert np.all(q0 > robot.q_lower) and np.all(q0 < robot.q_upper)
    robot.update(q0)
    np.testing.assert_allclose(robot.ee_position(), sc.reference(0.0).position, atol=1e-6)
    q = q0
    for t in np.linspace(0.0, sc.duration, 12):
        target = sc.reference(t).position.copy()
        assert np.all(target >= np.array(p.workspace_min) - 1e-9)
        assert np.all(target <= np.array(p.workspace_max) + 1e-9)
        q = robot.inverse_kinematics(target, None, q)  # raises if unreachable
        assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)
    robot.update(q0)
    own = SelfDistance(robot)
    times, qs = sc._rollout(RobotModel(), sc.instance.path, own)  # what the draw checked
    assert min(own.closest(q).distance for q in qs) > 0.0
    drawn = len(sc.instance.obstacles)
    assert p.n_obstacles[0] <= drawn <= p.n_obstacles[1] == sc.n_obstacles
    query = DistanceQuery(robot, drawn)
    obs = sc.obstacles(0.0)
    d = query.compute(obs.position[:drawn], obs.radius[:drawn]).distance
    assert np.all(d >= p.start_clearance - 1e-9), d
    assert np.all(obs.position[drawn:, 2] == -100.0) and not obs.visible[drawn:].any()
    for o in sc.instance.obstacles:
        assert min(o.start[2], o.end[2]) >= o.radius
        assert p.obstacle_speed[0] <= o.speed <= p.obstacle_speed[1]
        assert o.t_start >= p.obstacle_delay - 1e-9 and o.t_hit <= p.hit_time[1] * p.duration


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
@pytest.mark.parametrize("name", FAMILIES)
def test_every_sampled_instance_is_feasible(registry, robot, name, seed):
    _check_feasible(_sample(registry, name, seed), robot)


def test_an_aimed_obstacle_passes_through_its_body_point(registry, robot):
    sc = _sample(registry, "approach", 3)
    (o,) = sc.instance.obstacles
    pos = sc.obstacles(o.t_hit).position[0]
    robot.update(sc.initial_configuration(robot))  # approach holds: the robot is still
    from oacfw_plugins.scenarios._family import body_point

    assert np.linalg.norm(pos - body_point(robot, o.target)) < 0.02  # 50 Hz rollout drift


def test_a_task_the_robot_cannot_do_without_hitting_itself_is_never_drawn(registry):
    # holding the EE (pointing down) at floor level beside the base folds link 7 onto the
    # base: the link hulls interpenetrate (found by a grid search of IK solutions)
    with pytest.raises(ScenarioSamplingError, match=r"self-collision \(5x\)"):
        _sample(registry, "approach", 0, tasks=["hold"], workspace_min=(0.14, -0.21, 0.0),
                workspace_max=(0.16, -0.19, 0.01), max_attempts=5)


def test_infeasible_ranges_raise_a_clear_error(registry):
    with pytest.raises(ScenarioSamplingError, match="hit time window") as err:
        _sample(registry, "approach", 0, duration=1.0, max_attempts=5)
    assert "approach" in str(err.value) and "5 draws" in str(err.value)


def test_perception_faults_change_the_view_only(registry):
    clean = _sample(registry, "crossing", 11)
    faulty = _sample(registry, "crossing", 11, perception_faults=True)
    assert [o.start for o in faulty.instance.obstacles] == [o.start for o in clean.instance.obstacles]
    seen, hidden, late = [], 0, 0
    for t in np.arange(0.0, faulty.duration, 0.01):
        truth = faulty.obstacles(t)
        np.testing.assert_array_equal(truth.position, clean.obstacles(t).position)
        view = faulty.perceive(t, truth)
        hidden += int((~truth.visible[:len(faulty.instance.obstacles)]).sum())
        late += int(sum(t < o.detect_at for o in faulty.instance.obstacles))
        seen.append(view.position - truth.position)
        assert clean.perceive(t, clean.obstacles(t)) is clean.obstacles(t)
    noise = np.concatenate(seen)
    assert 0.005 < noise.std() < 0.015  # noise_std = 0.01 m per axis
    assert hidden > late > 0  # late detection plus dropouts


def test_min_jerk_and_circle_velocities_are_the_derivative_of_the_position():
    s, ds = min_jerk(0.5)
    assert s == pytest.approx(0.5) and ds == pytest.approx(1.875)
    path = Waypoints.chain([[0.4, 0, 0.3], [0.5, 0.1, 0.4], [0.4, 0.0, 0.3]], 0.2, [0.3], 0.5)
    circle = Circle((0.5, 0.0, 0.3), 0.15, 0.25, 0.3, -1.0)
    ts = np.arange(0.0, 4.0, 1e-3)
    for f in (path, circle):
        pos = np.array([f(t)[0] for t in ts])
        vel = np.array([f(t)[1] for t in ts])
        np.testing.assert_allclose(np.gradient(pos, ts, axis=0)[1:-1], vel[1:-1], atol=1e-5)
    speed = np.linalg.norm([path(t)[1] for t in ts], axis=1)
    assert speed.max() == pytest.approx(0.2, rel=1e-3)


def test_results_record_the_versioned_scenario_id_and_old_results_load(registry, tmp_path):
    params = {"duration": 2.0, "hit_time": (0.2, 0.9), "obstacle_delay": 0.0,
              "start_distance": (0.2, 0.3), "obstacle_speed": (0.3, 0.35)}
    res = run({"controller": {"name": "baseline"},
               "scenario": {"name": "approach", "params": params}, "seed": 2}, tmp_path / "a")
    assert res.status == "completed" and res.scenario_id == "approach-v1"
    assert json.loads((tmp_path / "a" / "result.json").read_text())["scenario_id"] == "approach-v1"
    raw = json.loads((tmp_path / "a" / "result.json").read_text())
    del raw["scenario_id"]  # a result written before versions
    (tmp_path / "old.json").write_text(json.dumps(raw))
    assert RunResult.load(tmp_path / "old.json").scenario_id is None


def test_the_leaderboard_never_mixes_scenario_versions(registry, tmp_path):
    from oacfw.reporting.leaderboard import build
    from oacfw.reporting.runs import load_runs

    res = run({"controller": {"name": "baseline"}, "scenario": {"name": "srdo",
               "params": {"duration": 0.05}}, "save_trace": False}, tmp_path / "v1")
    for sid in ("srdo-v2", None):  # a later version, and a result from before versions
        res.model_copy(update={"scenario_id": sid}).save(
            (tmp_path / str(sid)).mkdir() or tmp_path / str(sid) / "result.json")
    lb = build(*load_runs([tmp_path]), expected_scenarios=["srdo"])
    assert lb.scenarios == ["srdo", "srdo-v1", "srdo-v2"]
    assert all(lb.cell(lb.rows[0], s, "ee_error_rms").n == 1 for s in lb.scenarios)


def test_suite_v1_is_the_fixed_family_by_seed_matrix(registry):
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    from oacfw.cli.app import register_configs

    register_configs(registry)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("oacfw.conf", version_base="1.3"):
            cfg = compose("config", ["+experiment=suite-v1"], return_hydra_config=True)
            params = cfg.hydra.sweeper.params
            faults = compose("config", ["+scenario=crossing_faults", "+controller=baseline"])
    finally:
        GlobalHydra.instance().clear()
    assert params["+scenario"] == "approach,crossing,pick_place,crossing_faults"
    assert params.seed == "0,1,2,3,4,5"
    # the resolver keeps the installed ones, in order (the paper's four are built in)
    assert params["+controller"].startswith("baseline,flacco,ding,escobedo")
    assert faults.scenario.name == "crossing" and faults.scenario.perception_faults is True
