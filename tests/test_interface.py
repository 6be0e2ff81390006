"""CartesianInterface on the real IK: references, waypoints, modes, base link, swap, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_HAND_STACK, ROOT

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.handles import CartesianHandle, PointHandle, PosturalHandle
from cartesio_cli.interface.planning import planning_delay
from cartesio_cli.session import Session
from cartesio_cli.stack import load_problem, problem_from_dict

DT = 1e-3
PANDA = PANDA_HAND_STACK


def panda() -> tuple[Session, CartesianHandle]:
    session = Session.build(problem_from_dict(PANDA))
    hand = session.controller.get_task("Hand")
    assert isinstance(hand, CartesianHandle)
    return session, hand


def record(session: Session, hand: CartesianHandle, ticks: int) -> dict[str, np.ndarray]:
    """Reference pose/twist, actual pose and joint velocity for each tick."""
    log: dict[str, list[np.ndarray]] = {"p_ref": [], "twist": [], "p": [], "rot": [], "v": []}
    for _ in range(ticks):
        session.loop.tick()
        ref, twist = hand.get_pose_reference()
        log["p_ref"].append(ref.translation.copy())
        log["twist"].append(twist)
        current = hand.get_current_pose()
        log["p"].append(current.translation.copy())
        log["rot"].append(current.rotation.copy())
        log["v"].append(session.loop.v.copy())
    return {k: np.array(v) for k, v in log.items()}


def moved(pose: pin.SE3, dp: list[float], rpy: list[float] | None = None) -> pin.SE3:
    rot = pin.rpy.rpyToMatrix(np.array(rpy)) if rpy else np.eye(3)
    return pin.SE3(rot @ pose.rotation, pose.translation + np.array(dp))


def test_a_reference_step_respects_velocity_acceleration_and_jerk_limits() -> None:
    session, hand = panda()
    hand.set_velocity_limits(0.2, 0.5)
    hand.set_acceleration_limits(1.0, 2.0)
    hand.set_jerk_limits(10.0, 20.0)
    goal = moved(hand.get_current_pose(), [0.15, -0.1, -0.1])
    hand.set_pose_reference(goal)
    log = record(session, hand, 2500)
    p = log["p_ref"]
    v = np.diff(p, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    j = np.diff(a, axis=0) / DT
    assert np.abs(v).max() <= 0.2 * 1.01
    assert np.abs(a).max() <= 1.0 * 1.01
    assert np.abs(j).max() <= 10.0 * 1.01 + 1e-6
    assert np.abs(v).max() > 0.19  # the limit was actually reached
    assert hand.get_task_state() == "online"
    assert np.linalg.norm(hand.get_current_pose().translation - goal.translation) < 1e-5
    # The commanded joint velocities are smooth too: no step when the reference steps.
    dv = np.abs(np.diff(log["v"], axis=0)).max()
    assert dv < 0.05


def test_waypoints_are_reached_on_time_with_continuous_velocity() -> None:
    session, hand = panda()
    session.loop.run(0.3)  # waypoint times count from when they are sent, not from t = 0
    start = hand.get_current_pose()
    waypoints = [
        (1.0, moved(start, [0.1, 0.0, 0.0], [0.0, 0.0, 0.3])),
        (2.0, moved(start, [0.1, 0.1, -0.05], [0.2, 0.0, 0.3])),
        (3.0, moved(start, [0.0, 0.1, -0.1])),
    ]
    plan = hand.set_waypoints(waypoints)  # several: planned outside the tick
    assert plan is not None and plan.done()  # offline, at once
    assert hand.get_task_state() == "reaching"
    # The motion begins a fixed delay after the command (the same on every machine), and the
    # task holds meanwhile; waypoint times count from that start.
    delay = planning_delay(len(waypoints), DT)
    assert delay == pytest.approx(0.005 + 3 * 0.003)
    log = record(session, hand, 3200 + round(delay / DT))
    held = log["p"][: round(delay / DT) - 1]
    assert np.abs(held - start.translation).max() < 1e-9
    log = {key: values[round(delay / DT) :] for key, values in log.items()}
    for t, pose in waypoints:
        k = int(round(t / DT)) - 1  # log[k] is the state after tick k+1, at time (k+1) dt
        window = range(k - 1, k + 2)
        pos_err = min(np.linalg.norm(log["p"][i] - pose.translation) for i in window)
        rot_err = min(np.linalg.norm(pin.log3(log["rot"][i].T @ pose.rotation)) for i in window)
        assert pos_err < 1e-3 and rot_err < 1e-3, (t, pos_err, rot_err)
    for t, _ in waypoints[:2]:
        k = int(round(t / DT))
        speed = np.linalg.norm(log["twist"][k - 1])
        jump = np.linalg.norm(log["twist"][k] - log["twist"][k - 2])
        assert speed > 0.01 and jump < 0.01 * speed + 1e-3  # no stop-and-go, no kink
    assert hand.get_task_state() == "online"


def test_abort_stops_within_the_deceleration_limits() -> None:
    session, hand = panda()
    hand.set_acceleration_limits(2.0, 4.0)
    hand.set_pose_reference(moved(hand.get_current_pose(), [0.3, 0.0, 0.0]))
    record(session, hand, 300)
    hand.abort()
    log = record(session, hand, 600)
    speed = np.linalg.norm(log["twist"][:, :3], axis=1)
    decel = np.abs(np.diff(log["twist"][:, :3], axis=0) / DT).max()
    assert speed[0] > 0.1 and speed[-1] < 1e-9
    assert decel <= 2.0 * 1.01
    assert hand.get_task_state() == "online"


def test_velocity_mode_follows_the_twist_in_the_right_frame_and_expires() -> None:
    session, hand = panda()
    hand.set_control_mode("velocity")
    with pytest.raises(CartesioError, match="need position mode"):
        hand.set_pose_reference(hand.get_current_pose())
    # 5 cm/s along the hand's own z axis, re-sent every 50 ms (TTL 0.1 s) for 1 s.
    axis = hand.get_current_pose().rotation[:, 2]
    for _ in range(20):
        hand.set_velocity_reference([0, 0, 0.05, 0, 0, 0], frame="panda_hand_tcp")
        log = record(session, hand, 50)
    cruising = log["twist"][-1][:3]
    np.testing.assert_allclose(cruising, 0.05 * axis, atol=2e-3)
    measured = (log["p"][-1] - log["p"][-11]) / (10 * DT)
    np.testing.assert_allclose(measured, 0.05 * axis, atol=2e-3)
    # Last command: the motion must stop within TTL + braking time.
    after = record(session, hand, 400)
    speed = np.linalg.norm(after["twist"][:, :3], axis=1)
    braking = 0.05 / hand.get_limits().max_linear_acceleration + 0.05  # + jerk phase margin
    stop_tick = int(np.argmax(speed < 1e-9))
    assert speed[-1] < 1e-9 and stop_tick * DT <= 0.1 - 0.05 + braking + 0.01
    assert hand.get_task_state() == "online"


def test_mode_switch_back_to_position_holds_without_a_spike() -> None:
    session, hand = panda()
    hand.set_control_mode("velocity")
    hand.set_velocity_reference([0.05, 0, 0, 0, 0, 0])
    before = record(session, hand, 60)
    hand.set_control_mode("position")
    after = record(session, hand, 60)
    switch = np.linalg.norm(after["v"][0])
    around = max(np.linalg.norm(before["v"][-1]), np.linalg.norm(before["v"][-2]))
    assert switch <= around * 1.05 + 1e-9
    assert hand.get_control_mode() == "position"
    hand.set_control_mode("disabled")
    assert not session.controller.task("Hand").active
    hand.set_control_mode("position")  # re-enabled: holds where it is, no jump
    hold = record(session, hand, 20)
    assert np.abs(hold["v"]).max() < 1e-3


def test_base_link_switch_does_not_move_the_robot_and_new_references_are_in_the_new_base() -> None:
    session = Session.build("stacks/centauro.yaml")
    arm = session.controller.get_task("LeftArm")
    assert isinstance(arm, CartesianHandle)
    session.loop.run(2.5)  # the stack's targets: both hands go down
    v_before = [np.linalg.norm(session.loop.v)]
    for _ in range(3):
        session.loop.tick()
        v_before.append(np.linalg.norm(session.loop.v))
    world_pose = session.robot.frame_pose("arm1_8")
    arm.set_base_link("torso_2")
    session.loop.tick()
    v_switch = np.linalg.norm(session.loop.v)
    assert v_switch <= max(v_before[-2:]) * 1.05 + 1e-9
    assert (
        np.linalg.norm(session.robot.frame_pose("arm1_8").translation - world_pose.translation)
        < 1e-4
    )
    # A reference in torso_2 coordinates: 5 cm along the torso's x axis.
    in_torso = arm.get_current_pose()
    goal = pin.SE3(in_torso.rotation, in_torso.translation + [0.05, 0, 0])
    arm.set_pose_reference(goal)
    session.loop.run(2.0)
    assert arm.get_base_link() == "torso_2"
    assert np.linalg.norm(arm.get_current_pose().translation - goal.translation) < 1e-4


def test_controller_swap_mid_motion_keeps_joint_positions_continuous() -> None:
    session, hand = panda()
    hand.set_pose_reference(moved(hand.get_current_pose(), [0.2, 0, 0]))
    record(session, hand, 200)
    q_before = session.loop.q.copy()
    new = session.loop.load_controller("ik")
    assert new is session.controller and new is not hand._ci
    session.loop.tick()
    step = np.abs(session.loop.q - q_before).max()
    assert step < 2e-3  # one tick of motion at most, no jump
    new_hand = new.get_task("Hand")
    assert isinstance(new_hand, CartesianHandle)
    assert (
        np.linalg.norm(
            new_hand.get_pose_reference()[0].translation - new_hand.get_current_pose().translation
        )
        < 1e-3
    )
    with pytest.raises(CartesioError, match=r"unknown controller 'iq' \(available: .*ik"):
        session.loop.load_controller("iq")


def test_com_and_postural_handles() -> None:
    problem = load_problem(ROOT / "stacks" / "g1.yaml")
    problem.targets = {}  # this test sends its own references
    session = Session.build(problem)
    com = session.controller.get_task("Com")
    posture = session.controller.get_task("Postural")
    assert isinstance(com, PointHandle) and isinstance(posture, PosturalHandle)
    target = com.get_current_position() + [0.02, 0.0, -0.03]
    com.set_position_reference(target)
    posture.set_reference_posture({"left_elbow_joint": 0.5})
    session.loop.run(3.0)
    np.testing.assert_allclose(com.get_current_position(), target, atol=1e-4)
    assert posture.get_reference_posture()["left_elbow_joint"] == 0.5
    with pytest.raises(CartesioError, match="left_elbow_jiont.*did you mean 'left_elbow_joint'"):
        posture.set_reference_posture({"left_elbow_jiont": 0.5})


BAD_CALLS = [
    (lambda h: h.set_pose_reference(pin.SE3(np.eye(3), np.array([np.nan, 0, 0]))), "not finite"),
    (lambda h: h.set_pose_reference(pin.SE3(2 * np.eye(3), np.zeros(3))), "not a rotation"),
    (lambda h: h.set_velocity_limits(-1.0, 1.0), "must be a finite number in [0.0001, 10], got -1"),
    (lambda h: h.set_velocity_limits(1e-300, 1.0), "linear velocity limit must be"),
    (lambda h: h.set_jerk_limits(1.0, 1e300), "angular jerk limit must be"),
    (lambda h: h.set_lambda(1e300), "lambda must be a finite number in [0, 1]"),
    (lambda h: h.set_lambda(True), "lambda must be"),
    (lambda h: h.set_control_mode("position\x00x"), "control mode must be one of"),
    (lambda h: h.set_weight([1.0] * 1_000_000), "weight (a number or 6 numbers"),
    (
        lambda h: h.set_pose_reference(pin.SE3(np.eye(3), np.array([1e4, 0.0, 0.0]))),
        "out of range",
    ),
    (
        lambda h: h.set_pose_reference(pin.SE3(np.eye(3), np.array([100.0, 0.0, 0.0]))),
        "beyond the",
    ),
    (
        lambda h: h.set_waypoints([(1.0, h.get_current_pose()), (0.5, h.get_current_pose())]),
        "increasing",
    ),
    (lambda h: h.set_base_link("torso_3"), "unknown base link 'torso_3'"),
    (
        lambda h: h.set_control_mode("fast"),
        "control mode must be one of position, velocity, disabled, got 'fast'",
    ),
    (lambda h: h.set_lambda(float("nan")), "lambda must be"),
]


@pytest.mark.parametrize(("call", "words"), BAD_CALLS)
def test_bad_calls_raise_one_clear_error_and_keep_the_reference(call, words) -> None:  # type: ignore[no-untyped-def]
    session, hand = panda()
    before = hand.get_pose_reference()[0]
    with pytest.raises(CartesioError) as info:
        call(hand)
    message = info.value.format()
    assert "task 'Hand'" in message and words in message, message
    session.loop.run(0.05)
    assert np.allclose(hand.get_pose_reference()[0].homogeneous, before.homogeneous)
    with pytest.raises(CartesioError, match="unknown task 'Hnad'.*did you mean 'Hand'"):
        session.controller.get_task("Hnad")


def test_quaternion_helper_rejects_non_unit_quaternions() -> None:
    from cartesio_cli.validation import se3_from_quaternion as pose_from_quaternion

    pose = pose_from_quaternion([0, 0, 1], [0, 0, 0, 1], task="Hand")
    assert np.allclose(pose.rotation, np.eye(3))
    with pytest.raises(CartesioError, match="not unit"):
        pose_from_quaternion([0, 0, 1], [0, 0, 0, 2], task="Hand")
    with pytest.raises(CartesioError, match="not unit"):
        pose_from_quaternion([0, 0, 1], [0, 0, 0, 0], task="Hand")


@pytest.mark.parametrize("command", ["pose", "waypoint"])
def test_a_new_reference_during_waypoints_starts_where_the_reference_is(command: str) -> None:
    """Mid-trajectory, a new target continues from the moving reference: no jump back."""
    session, hand = panda()
    start = hand.get_pose_reference()[0]
    hand.set_waypoints([(1.0, moved(start, [0.0, 0.0, -0.10]))])
    record(session, hand, 500)  # halfway
    before = hand.get_pose_reference()[0].translation.copy()
    assert np.linalg.norm(before - start.translation) > 0.03
    here = hand.get_pose_reference()[0]
    if command == "pose":
        hand.set_pose_reference(here)
    else:
        hand.set_waypoints([(0.5, here)])
    log = record(session, hand, 2)
    # one tick at the trajectory's speed is well under a millimetre; going back was 5 cm
    assert np.linalg.norm(log["p_ref"][0] - before) < 1e-3
    session.close()


def test_lower_velocity_limits_apply_to_a_twist_being_streamed() -> None:
    session, hand = panda()
    hand.set_control_mode("velocity")
    twist = [0.0, 0.0, -0.5, 0.0, 0.0, 0.0]
    for _ in range(50):
        hand.set_velocity_reference(twist)
        session.loop.tick()
    hand.set_velocity_limits(0.1, 1.0)
    for _ in range(300):
        hand.set_velocity_reference(twist)
        session.loop.tick()
    speed = float(np.linalg.norm(hand.get_pose_reference()[1][:3]))
    assert speed == pytest.approx(0.1, abs=1e-9)
    session.close()


def test_a_part_that_fails_to_close_does_not_keep_the_others_open() -> None:
    session, _ = panda()
    closed: list[str] = []

    class Part:
        def __init__(self, name: str, fails: bool = False) -> None:
            self.name, self.fails = name, fails

        def attach(self, session: Session) -> None: ...

        def close(self) -> None:
            closed.append(self.name)
            if self.fails:
                raise OSError(f"{self.name} cannot write")

        def summary(self) -> str | None:
            return None

    session.attach(Part("video"))
    session.attach(Part("snapshot", fails=True))
    with pytest.raises(OSError, match="snapshot cannot write"):
        session.close()
    assert closed == ["snapshot", "video"]
