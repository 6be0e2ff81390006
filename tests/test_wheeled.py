"""The wheeled controller and its wheel tasks on the kinematic CENTAURO: pure rolling,
no side slip, steering, and the stack format."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, robot

from cartesio_cli.backends.kinematic import KinematicBackend
from cartesio_cli.controllers.wheeled import WheeledController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.runtime.loop import ControlLoop
from cartesio_cli.stack import load_problem
from cartesio_cli.stack.task_parser import build_spec
from cartesio_cli.tasks.wheels import SteeringTask, WheelRollingTask

STACK = ROOT / "stacks" / "centauro_wheeled.yaml"
DT = 0.005
RADIUS = 0.124
WHEELS = ("wheel_1", "wheel_2", "wheel_3", "wheel_4")


def wheeled() -> tuple[WheeledController, ControlLoop]:
    model = robot("centauro")
    ctl = WheeledController(model, load_problem(STACK), DT)
    loop = ControlLoop(model, ctl, KinematicBackend(model.q_home, model.nv), DT)
    ctl.driver = loop.tick
    return ctl, loop


def joint_q(model: RobotModel, q: np.ndarray, joint: str) -> float:
    return float(q[model.model.joints[model.model.getJointId(joint)].idx_q])


def run_waist(ctl: WheeledController, loop: ControlLoop, goal: pin.SE3, duration: float) -> float:
    """Move the waist to ``goal`` in ``duration`` s (then 0.5 s more); the largest contact
    velocity of any wheel at any tick (m/s)."""
    ctl.get_task("Waist").set_waypoints([(duration, goal)])
    worst = 0.0
    for _ in range(round((duration + 0.5) / DT)):
        result = loop.tick()
        assert result.ok, result.message
        for velocity in ctl.contact_velocities().values():
            worst = max(worst, float(np.abs(velocity).max()))
    loop.robot.update(loop.q)
    return worst


def test_the_wheeled_stack_keeps_its_structure() -> None:
    problem = load_problem(STACK)
    assert problem.warnings == []
    labels = [[t.label for t in level.tasks] for level in problem.levels]
    assert labels[0][:5] == ["Waist", "Wheel1", "Wheel2", "Wheel3", "Wheel4"]
    assert "Steering1" in labels[0] and labels[-1] == ["Postural"]
    rolling = [c for c in problem.constraints if c.type == "WheelRolling"]
    assert [c.label for c in rolling] == ["Rolling1", "Rolling2", "Rolling3", "Rolling4"]
    assert rolling[0].params == {  # type: ignore[attr-defined]
        "wheel_name": "wheel_1",
        "wheel_radius": RADIUS,
        "contact_plane_normal": (0.0, 0.0, 1.0),  # the defaults, filled in
        "include_z_axis": False,
    }
    ctl, _ = wheeled()
    assert ctl.name == "wheeled" and ctl.waist is not None and ctl.waist.distal_link == "pelvis"
    assert len(ctl.rolling) == 4 and len(ctl.steering) == 4
    assert [s.steering_joint for s in ctl.steering] == [f"ankle_yaw_{k}" for k in range(1, 5)]
    assert ctl.get_task("Rolling1").kind == "WheelRolling"  # a generic handle: active, lambda...


def test_it_refuses_a_stack_without_rolling_and_explains() -> None:
    with pytest.raises(CartesioError, match="needs a stack with WheelRolling tasks"):
        WheeledController(robot("centauro"), load_problem(ROOT / "stacks" / "centauro.yaml"))
    with pytest.raises(CartesioError, match="floating-base robot"):
        WheeledController(robot("panda"), load_problem(STACK))


def test_the_rolling_rows_are_the_contact_point_velocity() -> None:
    """J v equals the finite-difference velocity of the wheel's material contact point."""
    model = robot("centauro")
    rng = np.random.default_rng(7)
    q = pin.integrate(model.model, model.q_home, rng.normal(scale=0.2, size=model.nv))
    model.update(q)
    task = WheelRollingTask(
        build_spec(
            "WheelRolling", "R", wheel_name="wheel_2", wheel_radius=RADIUS, include_z_axis=True
        ),
        model,
    )
    task.compute()
    wheel = model.frame_id("wheel_2")
    point_in_wheel = model.data.oMf[wheel].actInv(task.contact_point)
    v = rng.normal(size=model.nv)
    eps = 1e-7
    model.update(pin.integrate(model.model, q, v * eps))
    moved = model.data.oMf[wheel].act(point_in_wheel)
    fd = task.rows_world @ ((moved - task.contact_point) / eps)
    np.testing.assert_allclose(task.J @ v, fd, rtol=1e-5, atol=1e-5)
    # the rows are [rolling direction, lateral, normal]; the contact point is on the floor
    np.testing.assert_allclose(task.rows_world[2], [0.0, 0.0, 1.0])
    assert abs(task.rows_world[0] @ task.rows_world[1]) < 1e-12


def test_driving_straight_spins_the_wheels_without_steering_or_slip() -> None:
    ctl, loop = wheeled()
    model = loop.robot
    q0 = loop.q.copy()
    start = model.frame_pose("pelvis")
    goal = pin.SE3(start.rotation, start.translation + [0.30, 0.0, 0.0])
    worst = run_waist(ctl, loop, goal, 2.0)
    assert worst < 1e-6  # pure rolling, no side slip, at every tick
    moved = model.frame_pose("pelvis").translation - start.translation
    np.testing.assert_allclose(moved, [0.30, 0.0, 0.0], atol=2e-3)
    spins = model.difference(q0, loop.q)
    for k, sign in zip(range(1, 5), (1, -1, 1, -1), strict=True):  # axes +y, -y, +y, -y
        assert spins[model.dof_index(f"j_wheel_{k}")] == pytest.approx(
            sign * 0.30 / RADIUS, rel=0.02
        )
        steer = joint_q(model, loop.q, f"ankle_yaw_{k}") - joint_q(model, q0, f"ankle_yaw_{k}")
        assert abs(steer) < 0.02


def test_turning_on_the_spot_steers_tangentially_and_rolls_the_arc() -> None:
    ctl, loop = wheeled()
    model = loop.robot
    q0 = loop.q.copy()
    start = model.frame_pose("pelvis")
    goal = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, math.pi / 2) @ start.rotation, start.translation)
    worst = run_waist(ctl, loop, goal, 4.0)
    assert worst < 1e-6
    pelvis = model.frame_pose("pelvis")
    yaw = math.atan2(pelvis.rotation[1, 0], pelvis.rotation[0, 0])
    assert math.degrees(yaw) == pytest.approx(90.0, abs=0.5)
    assert np.linalg.norm(pelvis.translation[:2] - start.translation[:2]) < 0.01
    spins = model.difference(q0, loop.q)
    arc = math.hypot(0.349, 0.35) * math.pi / 2  # each wheel's path around the pelvis
    for k in range(1, 5):
        assert abs(spins[model.dof_index(f"j_wheel_{k}")]) == pytest.approx(arc / RADIUS, rel=0.05)
        steer = joint_q(model, loop.q, f"ankle_yaw_{k}") - joint_q(model, q0, f"ankle_yaw_{k}")
        assert abs(steer) == pytest.approx(math.pi / 4, abs=0.03)  # the short way, 45°


def test_steering_takes_the_short_way_keeps_its_sense_and_holds_below_the_deadzone() -> None:
    model = robot("centauro")
    spec = build_spec("CentauroSteering", "S", wheel_name="wheel_1", deadzone=0.01)
    task = SteeringTask(spec, model)
    q0 = task.target
    assert abs(task.heading()) < 1e-6  # wheel 1 rolls along +x at home

    def turned() -> float:
        """The wheel's heading change: ankle_yaw_1's axis points down, +q turns it right."""
        return -math.remainder(task.target - q0, 2 * math.pi)

    task._update_target(np.array([-0.5, 0.5, 0.0]))  # 135° to the left: roll backwards
    assert turned() == pytest.approx(-math.pi / 4, abs=1e-3)
    task._update_target(np.array([0.0, 0.5, 0.0]))  # 90°: ±90° tie, keep rolling backwards
    assert turned() == pytest.approx(-math.pi / 2, abs=1e-3)
    task._update_target(np.array([0.0, -0.005, 0.0]))  # 5 mm/s: inside the deadzone, hold
    assert turned() == pytest.approx(-math.pi / 2, abs=1e-3)
    task._update_target(np.array([0.5, -0.0005, 0.0]))  # straight ahead again
    assert turned() == pytest.approx(0.0, abs=2e-3)


@pytest.mark.parametrize(
    ("kind", "keys", "words"),
    [
        ("WheelRolling", {"wheel_name": "wheel_1"}, "needs 'wheel_radius'"),
        ("WheelRolling", {"wheel_name": "wheel_1", "wheel_radius": -1.0}, "positive number"),
        ("WheelRolling", {"wheel_radius": 0.1}, "needs 'wheel_name'"),
        ("WheelRolling", {"wheel_name": "w", "wheel_radius": 0.1, "spin": 1}, "unknown key"),
        (
            "WheelRolling",
            {"wheel_name": "w", "wheel_radius": 0.1, "contact_plane_normal": [0, 0, 0]},
            "non-zero 3-vector",
        ),
        ("CentauroSteering", {"wheel_name": "w", "max_steering_speed": 0}, "positive number"),
        ("CentauroSteering", {"wheel_name": "w", "hysteresis": 4.0}, "[0, pi)"),
    ],
)
def test_bad_wheel_keys_fail_with_the_key_named(kind: str, keys: dict, words: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(CartesioError, match=words.replace("[", r"\[").replace(")", r"\)")):
        build_spec(kind, "T", **keys)


def test_bad_wheel_links_fail_with_the_key_named() -> None:
    model = robot("centauro")
    with pytest.raises(CartesioError, match=r"key 'wheel_name': unknown .*'wheel_9'"):
        WheelRollingTask(
            build_spec("WheelRolling", "T", wheel_name="wheel_9", wheel_radius=0.1), model
        )
    with pytest.raises(CartesioError, match="does not hang from a 1-dof"):
        WheelRollingTask(
            build_spec("WheelRolling", "T", wheel_name="pelvis", wheel_radius=0.1), model
        )


def test_a_missing_stack_file_is_reported(tmp_path: Path) -> None:
    with pytest.raises(CartesioError, match="stack file not found"):
        load_problem(tmp_path / "nope.yaml")
