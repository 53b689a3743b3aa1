"""The PyBullet plant: parity with the kinematic plant, FK, contacts, self-collision, tools.

Skipped as a whole when PyBullet is not installed.  About a minute on a 2-core VM.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
import warnings

import numpy as np
import pinocchio as pin
import pytest

if importlib.util.find_spec("pybullet") is None:  # not importorskip: that prints the banner
    pytest.skip("pybullet is not installed (pip install 'oacfw[pybullet]')",
                allow_module_level=True)

from oacfw.distance import SELF_CONTACT_TOLERANCE  # noqa: E402
from oacfw.errors import OacfwError, ParameterError, RunError  # noqa: E402
from oacfw.params import validate_params  # noqa: E402
from oacfw.registry import Registry  # noqa: E402
from oacfw.robot import Q_READY, RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw.trace import RunData, Trace  # noqa: E402
from oacfw.types import Obstacles  # noqa: E402
from oacfw_plugins.plants import pybullet_tools  # noqa: E402
from oacfw_plugins.plants._pybullet_sim import PandaSim, srdf_disabled_pairs  # noqa: E402
from oacfw_plugins.plants.pybullet import PyBulletParams, PyBulletPlant  # noqa: E402
from oacfw_plugins.scenarios.srdo import SRDO  # noqa: E402

DT = 1e-3
#: Documented parity tolerance: the baseline's EE path on PyBullet stays within 1 mm of
#: its path on the kinematic plant.  Measured: 8e-6 m with the default Dantzig solver,
#: 1.7e-4 m with PGS (its velocity motors lag by ~1e-3 rad/s under gravity, which the
#: task feedback corrects).
PARITY_TOL = 1e-3
#: A configuration where the hand's mesh hull penetrates panda_link2's by about 2 cm.
Q_SELF_COLLISION = np.array([0.044, 0.034, 0.851, -2.73, 0.581, 0.538, -0.078])
FK_LINKS = [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand", "panda_hand_tcp",
                                                       "panda_leftfinger"]


def _obstacle(pos, radius=0.0) -> Obstacles:
    return Obstacles(np.array([pos], float), np.zeros((1, 3)), np.array([radius]),
                     np.array([True]))


def _plant(**kw) -> PyBulletPlant:
    return PyBulletPlant(PyBulletParams(**kw), RobotModel(), DT)


def _run(tmp, name, controller="baseline", scenario="drdo", plant="pybullet", sparams=None,
         pparams=None, registry=None):
    out = tmp / name
    result = run({"controller": {"name": controller},
                  "scenario": {"name": scenario, "params": sparams or {}},
                  "plant": {"name": plant, "params": pparams or {}}}, out, registry=registry)
    return result, RunData.load(out)


@pytest.fixture(scope="module")
def parity_runs(tmp_path_factory):
    """The baseline on DRDO without obstacle, 10 s, on both plants."""
    tmp = tmp_path_factory.mktemp("parity")
    none = {"obstacle_enabled": False}
    runs = {p: _run(tmp, p, plant=p, sparams=none) for p in ("kinematic", "pybullet")}
    runs["pybullet-pgs"] = _run(tmp, "pgs", sparams=none, pparams={"solver": "pgs"})
    return runs


@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    """SRDO with a 5 cm obstacle: the baseline does not avoid, the obstacle hits the arm."""
    tmp = tmp_path_factory.mktemp("contact")
    return _run(tmp, "srdo", scenario="srdo",
                sparams={"obstacle_radius": 0.05, "duration": 6.0})


# --- import and configuration -------------------------------------------------------
def test_plugin_import_is_lazy_and_pybullet_import_is_quiet():
    code = ("import sys, oacfw_plugins.plants.pybullet as m\n"
            "assert 'pybullet' not in sys.modules, 'plugin import loaded pybullet'\n"
            "from oacfw_plugins.plants._pybullet_sim import import_pybullet\n"
            "import_pybullet(); assert 'pybullet' in sys.modules\n"
            "from oacfw.robot import RobotModel, Q_READY\n"
            "from oacfw.types import Obstacles\n"
            "for solver in ('dantzig', 'pgs'):\n"
            "    p = m.PyBulletPlant(m.PyBulletParams(solver=solver), RobotModel(), 1e-3)\n"
            "    p.reset(Q_READY, Obstacles.empty()); p.close()\n")
    proc = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "pybullet build time" not in proc.stdout + proc.stderr
    assert proc.stdout == "" and proc.stderr == ""


def test_missing_pybullet_gives_install_hint():
    code = ("import sys; sys.modules['pybullet'] = None\n"
            "from oacfw_plugins.plants._pybullet_sim import import_pybullet, PyBulletMissing\n"
            "try:\n    import_pybullet()\nexcept PyBulletMissing as e:\n    print(e)\n")
    proc = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True,
                          text=True, timeout=120)
    assert "pip install 'oacfw[pybullet]'" in proc.stdout, proc.stdout + proc.stderr


def test_params_are_validated():
    with pytest.raises(ParameterError, match="self_collision_exclude"):
        validate_params(PyBulletParams, {"self_collision_exclude": "none"}, "plant",
                        "plant pybullet")
    with pytest.raises(ParameterError, match="min_obstacle_radius"):
        validate_params(PyBulletParams, {"min_obstacle_radius": 0}, "plant", "plant pybullet")


def test_gui_without_display_is_a_clear_error(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(OacfwError, match="oacfw-animate"):
        PandaSim(gui=True)


# --- the plant model -----------------------------------------------------------------
def test_motor_torques_are_the_urdf_effort_limits():
    plant = _plant()
    try:
        plant.reset(Q_READY, Obstacles.empty())
        np.testing.assert_array_equal(plant.sim.max_torque, [87.0] * 4 + [12.0] * 3)
        # a step to full speed from rest is torque-limited: the measured velocity lags
        cmd = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.5])
        state = plant.step(cmd, Obstacles.empty())
        torques = _torques(plant)
        assert np.all(np.abs(torques) <= plant.sim.max_torque + 1e-6)
        assert abs(torques[0]) == pytest.approx(87.0) and abs(torques[6]) == pytest.approx(12.0)
        assert 0.0 < state.qd[0] < 0.5 * cmd[0]
    finally:
        plant.close()


def _torques(plant) -> np.ndarray:
    pb, sim = plant.sim.pb, plant.sim
    return np.array([pb.getJointState(sim.robot, j, physicsClientId=sim.cid)[3]
                     for j in sim.arm])


@pytest.mark.parametrize("solver, tol", [("dantzig", 1e-9), ("pgs", 1e-3)])
def test_gravity_is_held_by_the_velocity_motors(solver, tol):
    plant = _plant(solver=solver)
    try:
        plant.reset(Q_READY, Obstacles.empty())
        for _ in range(1000):
            state = plant.step(np.zeros(7), Obstacles.empty())
        assert state.t == pytest.approx(1.0)
        # no position loop in the plant: Dantzig holds the zero velocity exactly, PGS
        # leaves ~5e-4 rad/s, i.e. < 1 mrad in 1 s
        assert np.abs(state.q - Q_READY).max() < tol
        tau = _torques(plant)
        # the motors carry the arm: shoulder and elbow torques of several Nm
        assert abs(tau[1]) > 1.0 and abs(tau[3]) > 1.0
        assert np.all(np.abs(tau) <= plant.sim.max_torque + 1e-9)
    finally:
        plant.close()
    free = _plant(gravity=False, solver=solver)
    try:
        free.reset(Q_READY, Obstacles.empty())
        for _ in range(200):
            state = free.step(np.zeros(7), Obstacles.empty())
        assert np.abs(state.q - Q_READY).max() < 1e-6
        assert np.abs(_torques(free)).max() < 1e-3
    finally:
        free.close()


def test_fk_of_measured_state_matches_pybullet_links(robot):
    plant = _plant()
    cmd = np.array([0.3, -0.2, 0.25, 0.3, -0.5, 0.4, 0.6])
    try:
        state = plant.reset(Q_READY, Obstacles.empty())
        worst = 0.0
        for k in range(600):
            state = plant.step(cmd, Obstacles.empty())
            if k % 100 == 99:
                robot.update(state.q)
                for link in FK_LINKS:
                    p_pin = robot.data.oMf[robot.model.getFrameId(link)].translation
                    worst = max(worst, np.linalg.norm(plant.sim.link_position(link) - p_pin))
        assert worst < 1e-6
        assert np.abs(state.q - Q_READY).max() > 0.1  # the arm really moved
    finally:
        plant.close()


def test_command_is_clipped_to_eq2_bounds_at_a_limit(robot):
    q = Q_READY.copy()
    q[3] = robot.q_upper[3] - 1e-4  # joint 4 just below its upper limit
    plant = _plant(gravity=False)
    try:
        plant.reset(q, Obstacles.empty())
        for _ in range(100):
            state = plant.step(np.array([0, 0, 0, 2.0, 0, 0, 0]), Obstacles.empty())
        assert state.q[3] <= robot.q_upper[3] + 1e-4
        for bad in (np.full(7, np.nan), np.array([np.inf, -np.inf, 0, 0, 0, 0, 0])):
            with pytest.raises(RunError, match="non-finite"):
                plant.step(bad, Obstacles.empty())
    finally:
        plant.close()


# --- parity with the kinematic plant ---------------------------------------------------
@pytest.mark.parametrize("which", ["pybullet", "pybullet-pgs"])
def test_parity_with_kinematic_plant_on_drdo_circle(parity_runs, which):
    (rk, dk), (rp, dp) = parity_runs["kinematic"], parity_runs[which]
    assert rk.status == rp.status == "completed"
    assert rp.plant.name == "pybullet" and len(dp.trace) == len(dk.trace) == 10000
    diff = np.linalg.norm(dp.trace.ee_pos - dk.trace.ee_pos, axis=1)
    assert diff.max() < PARITY_TOL, diff.max()
    err = np.linalg.norm(dp.trace.ee_pos - dp.trace.ee_pos_des, axis=1)
    assert err[500:].max() < 5e-4  # issue 2's baseline criterion is 5 mm; we get 0.2 mm
    # measured velocities: close to the commands but not copies of them
    gap = np.abs(dp.trace.qd[1:] - dp.trace.qd_cmd[:-1])
    assert 0.0 < gap.max() < 5e-3
    assert not dp.trace.in_contact.any() and not dp.trace.self_collision.any()


def test_replay_direct_checks_fk_against_the_trace(parity_runs, tmp_path, capsys):
    run_dir = parity_runs["pybullet"][1].run_dir
    assert pybullet_tools.replay_main([str(run_dir), "--direct"]) == 0
    out = capsys.readouterr().out
    worst = float(out.split("=")[-1].split()[0])
    assert worst < 1e-6
    # a trace whose EE column is off by 1 mm must fail the check
    bad = tmp_path / "bad"
    shutil.copytree(run_dir, bad)
    arrays = Trace.load(bad / "trace.npz").columns()
    arrays["ee_pos"] = arrays["ee_pos"] + np.array([1e-3, 0.0, 0.0])
    np.savez_compressed(bad / "trace.npz", **arrays)  # the full layout stores ee_pos
    assert pybullet_tools.replay_main([str(bad), "--direct"]) == 1


# --- contacts ------------------------------------------------------------------------
def test_obstacle_through_the_arm_touches_the_upper_arm(contact_run, robot):
    result, data = contact_run
    tr = data.trace
    assert result.status == "completed"
    links = set(tr.contact_link.tolist())
    assert set(tr.contact_other.tolist()) == {"obstacle:0"}
    assert "panda_link4" in links and links <= {"panda_link3", "panda_link4", "panda_link5"}
    steps = np.unique(tr.contact_step)
    assert len(steps) > 100 and tr.in_contact.sum() == len(steps)
    # the obstacle starts moving at 1 s from (0, -0.5, 0.6): no contact before it arrives
    assert tr.t[steps[0]] > 2.0
    # consistency with the capsule model (which encloses the meshes): a PyBullet contact
    # of a 5 cm sphere implies a negative capsule clearance (Bullet's slop: 2 mm)
    assert tr.clearance[steps, 0].max() < 2e-3
    assert result.metrics["collision_steps"] >= len(steps)
    # the contact pushes the arm off its target: the EE error grows well above tracking
    err = np.linalg.norm(tr.ee_pos - tr.ee_pos_des, axis=1)
    assert err[steps].max() > 0.01 and err[: steps[0]].max() < 1e-3


def test_same_config_gives_identical_trace(contact_run, tmp_path):
    """PyBullet is deterministic here: a second run (same process) repeats every column,
    contacts included."""
    _, first = contact_run
    _, again = _run(tmp_path, "again", scenario="srdo",
                    sparams={"obstacle_radius": 0.05, "duration": 6.0})
    a, b = first.trace, again.trace
    for key in a.keys():
        if key != "compute_us":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_obstacles_are_kinematic_and_not_pushed():
    plant = _plant()
    try:
        plant.reset(Q_READY, _obstacle((3.0, 3.0, 3.0), 0.05))
        target = (0.25, 0.0, 0.6)  # inside the upper arm at the ready posture
        obs = _obstacle(target, 0.05)
        seen = set()
        for _ in range(50):
            state = plant.step(np.zeros(7), obs)
            seen.update(plant.events.contacts)
        pos, _ = plant.sim.pb.getBasePositionAndOrientation(plant.sim.obstacle_ids[0],
                                                           physicsClientId=plant.sim.cid)
        np.testing.assert_allclose(pos, target, atol=1e-12)
        assert any(o == "obstacle:0" for _, o in seen)
        assert np.abs(state.q - Q_READY).max() > 1e-3  # the robot was pushed, not the sphere
        assert plant.events.terminated is None  # contacts do not end a run by default
    finally:
        plant.close()


def test_point_obstacle_collides_with_the_minimum_radius():
    plant = _plant(gravity=False)
    try:
        plant.reset(Q_READY, _obstacle((3.0, 3.0, 3.0), 0.0))
        assert plant.sim.obstacle_radius == [0.01]
        inside = plant.sim.link_position("panda_link2")  # the shoulder joint's centre
        plant.step(np.zeros(7), _obstacle(inside, 0.0))
        assert ("panda_link2", "obstacle:0") in plant.events.contacts
        plant.step(np.zeros(7), _obstacle((0.0, 0.0, 1.5), 0.0))  # 0.4 m above the arm
        assert plant.events.contacts == ()
    finally:
        plant.close()


def test_base_link_contact_is_detected():
    plant = _plant()
    try:
        plant.reset(Q_READY, _obstacle((3.0, 3.0, 3.0), 0.05))
        plant.step(np.zeros(7), _obstacle((0.1, 0.0, 0.05), 0.05))
        assert ("panda_link0", "obstacle:0") in plant.events.contacts
    finally:
        plant.close()


def test_terminate_on_contact_option():
    plant = _plant(terminate_on_contact=True)
    try:
        plant.reset(Q_READY, _obstacle((3.0, 3.0, 3.0), 0.05))
        plant.step(np.zeros(7), _obstacle((0.25, 0.0, 0.6), 0.05))
        reason = plant.events.terminated
        assert reason.startswith("contact: ") and reason.endswith("obstacle:0 at t=0.000 s")
        assert "panda_link7-obstacle:0" in reason
    finally:
        plant.close()


# --- self-collision --------------------------------------------------------------------
def _capsule_distance(robot: RobotModel, q, link_a: str, link_b: str) -> float:
    """Smallest coal distance between the capsules of two links at q."""
    import coal

    robot.update(q)
    gm = robot.capsules
    gd = pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
    best = np.inf
    for i, gi in enumerate(gm.geometryObjects):
        for j, gj in enumerate(gm.geometryObjects):
            if gi.name.startswith(link_a + "_") and gj.name.startswith(link_b + "_"):
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                ti = coal.Transform3s(gd.oMg[i].rotation, gd.oMg[i].translation)
                tj = coal.Transform3s(gd.oMg[j].rotation, gd.oMg[j].translation)
                coal.distance(gi.geometry, ti, gj.geometry, tj, req, res)
                best = min(best, res.min_distance)
    return best


@pytest.mark.parametrize("exclude", ["srdf", "adjacent"])
def test_self_collision_is_detected_and_ends_the_episode(exclude, robot):
    plant = _plant(self_collision_exclude=exclude)
    try:
        plant.reset(Q_READY, Obstacles.empty())
        plant.step(np.zeros(7), Obstacles.empty())
        assert plant.events.contacts == () and not plant.events.self_collision
        plant.reset(Q_SELF_COLLISION, Obstacles.empty())
        plant.step(np.zeros(7), Obstacles.empty())
        ev = plant.events
        assert ev.self_collision and ("panda_hand", "panda_link2") in ev.contacts
        # the ground truth decides the stop (the pair as SelfDistance names it)
        assert ev.terminated.startswith("self_collision: panda_link2-panda_hand at t=0.000 s")
    finally:
        plant.close()
    # the capsule model (which encloses the meshes) agrees that these links overlap
    assert _capsule_distance(robot, Q_SELF_COLLISION, "panda_hand", "panda_link2") < 0.0
    assert _capsule_distance(robot, Q_READY, "panda_hand", "panda_link2") > 0.05


def test_srdf_exclusions_lose_no_contact_and_are_needed(robot):
    """The 22 'Never' pairs of the SRDF never touch inside the joint limits (so excluding
    them, the default, loses nothing), while without the Adjacent/Default exclusions the
    arm would be 'in self-collision' at its ready posture."""
    srdf, adjacent = PandaSim(exclude="srdf"), PandaSim(exclude="adjacent")
    raw = PandaSim(exclude="adjacent")
    try:
        for a, b in srdf_disabled_pairs("adjacent"):  # undo the filtering on `raw`
            raw.pb.setCollisionFilterPair(raw.robot, raw.robot, raw.link_index[a],
                                          raw.link_index[b], 1, physicsClientId=raw.cid)
        raw.set_configuration(Q_READY)
        fake = {(c.link_a, c.other) for c in raw.detect()}
        assert ("panda_hand", "panda_link7") in fake or ("panda_rightfinger",
                                                          "panda_leftfinger") in fake
        rng = np.random.default_rng(7)
        hits = 0
        for _ in range(300):
            q = rng.uniform(robot.q_lower, robot.q_upper)
            found = []
            for sim in (srdf, adjacent):
                sim.set_configuration(q)
                found.append({(c.link_a, c.other) for c in sim.detect()})
            assert found[0] == found[1], q
            hits += bool(found[0])
        assert hits > 5  # random configurations do collide, and both filters see it
    finally:
        for sim in (srdf, adjacent, raw):
            sim.close()


def test_self_collision_without_termination_and_disabled():
    plant = _plant(terminate_on_self_collision=False)
    try:
        plant.reset(Q_SELF_COLLISION, Obstacles.empty())
        plant.step(np.zeros(7), Obstacles.empty())
        assert plant.events.self_collision and plant.events.terminated is None
    finally:
        plant.close()
    off = _plant(self_collision=False)
    try:
        off.reset(Q_SELF_COLLISION, Obstacles.empty())
        off.step(np.zeros(7), Obstacles.empty())
        assert not off.events.self_collision and off.events.terminated is None
    finally:
        off.close()


class _FoldedSRDO(SRDO):
    """SRDO starting in self-collision (a test scenario, registered only here)."""

    name = "srdo_folded"

    def initial_configuration(self, robot):
        super().initial_configuration(robot)
        return Q_SELF_COLLISION.copy()


def test_runner_reports_self_collision_termination(tmp_path):
    reg = Registry()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # entry points of plugins still being written
        reg.load_entry_points()
    reg.register("scenario", _FoldedSRDO)
    result, data = _run(tmp_path, "folded", scenario="srdo_folded", registry=reg)
    assert result.status == "terminated"
    assert result.termination.startswith("self_collision: panda_link2-panda_hand at t=0.000")
    assert len(data.trace) == 1 and data.trace.self_collision[0]
    # one definition: the step that ended the run is the metric's self-collision step
    assert data.trace.self_clearance[0] < SELF_CONTACT_TOLERANCE
    assert result.metrics["self_collision_steps"] == 1
    assert ("panda_hand", "panda_link2") in set(zip(data.trace.contact_link.tolist(),
                                                    data.trace.contact_other.tolist()))
    saved = json.loads((tmp_path / "folded" / "result.json").read_text())
    assert saved["status"] == "terminated"


# --- the same controller code on both plants ------------------------------------------
def _controllers() -> list[str]:
    from oacfw.registry import default_registry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        names = default_registry().names("controller")
    return [c for c in ("baseline", "flacco", "ding", "escobedo") if c in names]


@pytest.mark.parametrize("controller", _controllers())
def test_same_controller_runs_on_both_plants(controller, tmp_path):
    sp = {"duration": 3.0}
    runs = {p: _run(tmp_path, p, controller=controller, plant=p, sparams=sp)
            for p in ("kinematic", "pybullet")}
    (rk, dk), (rp, dp) = runs["kinematic"], runs["pybullet"]
    assert rk.status == "completed", rk.error
    assert rp.status in ("completed", "terminated"), rp.error
    assert rk.controller.name == rp.controller.name == controller
    assert rp.plant.name == "pybullet" and rk.plant.name == "kinematic"
    # before the obstacle starts moving (t < 1 s) both plants execute the same task
    n = min(len(dp.trace), 900)
    diff = np.linalg.norm(dp.trace.ee_pos[:n] - dk.trace.ee_pos[:n], axis=1)
    assert diff.max() < 2e-3, diff.max()
    assert np.isfinite(rp.metrics["ee_error_rms"])


# --- headless animation ----------------------------------------------------------------
def test_animation_renders_a_gif_that_shows_the_contact(contact_run, tmp_path, capsys):
    from PIL import Image

    result, data = contact_run
    out = tmp_path / "srdo.gif"
    code = pybullet_tools.animate_main([str(data.run_dir), "-o", str(out), "--width", "120",
                                        "--height", "90", "--fps", "5"])
    assert code == 0 and "wrote" in capsys.readouterr().out
    im = Image.open(out)
    assert im.size == (120, 90) and im.n_frames > 10  # Pillow merges identical frames

    frames, rate = pybullet_tools.render_frames(
        str(data.run_dir), fps=5, width=120, height=90, floor=False, label=False,
        obstacle_radius=0.05)
    assert rate == 5 and len(frames) == 30  # 6 s at 5 fps: one frame every 200 steps
    assert frames[0].shape == (90, 120, 3) and frames[0].dtype == np.uint8

    def orange(px):  # the obstacle while the plant reports a contact
        px = px.astype(int)
        return bool(((px[..., 0] > 170) & (px[..., 1] > 70) & (px[..., 1] < 180)
                     & (px[..., 2] < 80)).any())

    def red(px):
        px = px.astype(int)
        return bool(((px[..., 0] > 120) & (px[..., 1] < 60) & (px[..., 2] < 60)).any())

    # frame f shows step 200 f, and is marked if a contact happened in (200 (f - 1), 200 f]
    contact_frames = sorted({-(-int(k) // 200) for k in data.trace.contact_step})
    assert contact_frames and orange(frames[contact_frames[0]])
    assert red(frames[0]) and not orange(frames[0])
    assert not np.array_equal(frames[0], frames[contact_frames[0]])  # the robot moved
    with pytest.raises(SystemExit):
        pybullet_tools.animate_main([str(data.run_dir), "--fps", "0"])
    assert pybullet_tools.animate_main([str(tmp_path / "nope"), "-o", str(out)]) == 2


# --- GUI (opt-in: needs a display, e.g. Xvfb :57 & DISPLAY=:57 OACFW_GUI_TESTS=1) ---------
_GUI = bool(os.environ.get("OACFW_GUI_TESTS")) and bool(os.environ.get("DISPLAY"))


@pytest.mark.skipif(not _GUI, reason="GUI tests are opt-in: set OACFW_GUI_TESTS=1 and DISPLAY")
def test_gui_run_paces_to_real_time_and_computes_the_same_trace(tmp_path):
    sp = {"duration": 0.5, "obstacle_delay": 0.0, "obstacle_radius": 0.05}
    headless, dh = _run(tmp_path, "headless", scenario="srdo", sparams=sp)
    gui, dg = _run(tmp_path, "gui", scenario="srdo", sparams=sp, pparams={"gui": True})
    assert gui.status == headless.status == "completed", gui.error
    np.testing.assert_array_equal(dg.trace.q, dh.trace.q)
    assert gui.wall_time_s >= 0.5  # paced to the wall clock (0.5 s simulated)
    t0 = time.perf_counter()
    assert pybullet_tools.replay_main([str(dg.run_dir), "--speed", "2"]) == 0
    assert time.perf_counter() - t0 >= 0.25


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="MP4 needs ffmpeg on the PATH")
def test_animation_writes_mp4_with_ffmpeg(contact_run, tmp_path):
    _, data = contact_run
    frames, rate = pybullet_tools.render_frames(str(data.run_dir), fps=2, width=81,
                                                height=61, floor=False)
    out = pybullet_tools.write_animation(frames, rate, tmp_path / "run.mp4")
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp"  # an MP4 container
    if shutil.which("ffprobe"):
        probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_entries",
                                "stream=nb_read_frames,width,height", "-of", "csv=p=0",
                                str(out)], capture_output=True, text=True, check=True)
        width, height, n = (int(v) for v in probe.stdout.strip().split(","))
        assert (width, height, n) == (82, 62, len(frames))  # padded to even sizes
    with pytest.raises(OacfwError, match="unknown animation format"):
        pybullet_tools.write_animation(frames, rate, tmp_path / "run.avi")
