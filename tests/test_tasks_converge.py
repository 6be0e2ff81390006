"""Each task type converges on the real kinematics: relative Cartesian, subsets, Com, ..."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import controller, run

from cartesio_cli.stack.builders import Cartesian, JointLimits, Postural
from cartesio_cli.stack.problem import Problem


def test_relative_cartesian_task_with_a_moving_base_link() -> None:
    # The left hand relative to the right hand: both arms move, only the relative pose matters.
    stack = {
        "stack": [["W1", "W2", "W3", "W4"], ["Relative"], ["Postural"]],
        **{f"W{i}": {"type": "Cartesian", "distal_link": f"contact_{i}"} for i in range(1, 5)},
        "Relative": {
            "type": "Cartesian",
            "distal_link": "arm1_8",
            "base_link": "arm2_8",
            "lambda": 0.05,
        },
        "Postural": {"type": "Postural", "lambda": 0.01},
    }
    ctl = controller("centauro", stack)
    task = ctl.task("Relative")
    target = task.reference * pin.SE3(
        pin.rpy.rpyToMatrix(np.array([0.2, 0, 0.1])), np.array([0.0, 0.0, -0.1])
    )
    task.reference = target
    run(ctl, 1500)
    current = ctl.robot.pose(ctl.robot.frame_id("arm1_8"), ctl.robot.frame_id("arm2_8"))
    assert np.linalg.norm(pin.log6(current.actInv(target)).vector) < 1e-6


def test_index_subset_moves_only_the_selected_directions_to_the_target() -> None:
    stack = {
        "stack": [["Z"], ["Postural"]],
        "Z": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "indices": [2], "lambda": 0.05},
        "Postural": {"type": "Postural", "lambda": 0.01},
    }
    ctl = controller("panda", stack)
    task = ctl.task("Z")
    start = task.reference.translation.copy()
    task.reference = pin.SE3(task.reference.rotation, start + [0.3, 0.3, -0.1])
    run(ctl, 2000)
    hand = ctl.robot.frame_pose("panda_hand_tcp").translation
    assert abs(hand[2] - (start[2] - 0.1)) < 1e-6
    assert np.linalg.norm(hand[:2] - start[:2]) < 0.05  # x, y were not asked to go +0.3


def test_com_task_on_the_humanoid_with_feet_held() -> None:
    stack = {
        "stack": [["LeftFoot", "RightFoot"], ["Com"], ["Postural"]],
        "LeftFoot": {"type": "Cartesian", "distal_link": "left_ankle_roll_link"},
        "RightFoot": {"type": "Cartesian", "distal_link": "right_ankle_roll_link"},
        "Com": {"type": "Com", "lambda": 0.05},
        "Postural": {"type": "Postural", "lambda": 0.01},
    }
    ctl = controller("g1", stack)
    com = ctl.task("Com")
    com.reference = com.reference + np.array([0.03, 0.05, -0.08])
    feet = ctl.robot.frame_pose("left_ankle_roll_link")
    run(ctl, 1500)
    np.testing.assert_allclose(ctl.robot.com(), com.reference, atol=1e-6)
    after = ctl.robot.frame_pose("left_ankle_roll_link")
    assert np.linalg.norm(pin.log6(after.actInv(feet)).vector) < 1e-8


def test_postural_task_reaches_its_reference_and_respects_weights_map() -> None:
    stack = {
        "stack": [["Postural"]],
        "Postural": {"type": "Postural", "lambda": 0.05, "weight": {"panda_joint1": 0.0}},
    }
    ctl = controller("panda", stack)
    posture = ctl.task("Postural")
    q0 = ctl.robot.q.copy()
    posture.reference = q0 + 0.3
    q = run(ctl, 1000)
    np.testing.assert_allclose(q[1:], q0[1:] + 0.3, atol=1e-6)
    assert abs(q[0] - q0[0]) < 1e-6  # weight 0: joint 1 is not driven


def test_gaze_points_the_head_camera_at_a_target() -> None:
    stack = {
        "stack": [["W1", "W2", "W3", "W4"], ["Gaze"]],
        **{f"W{i}": {"type": "Cartesian", "distal_link": f"contact_{i}"} for i in range(1, 5)},
        "Gaze": {"type": "Gaze", "distal_link": "d435_head_motor", "lambda": 0.05},
    }
    ctl = controller("centauro", stack)
    gaze = ctl.task("Gaze")
    point = np.array([1.0, 0.6, 0.3])
    gaze.reference = pin.SE3(np.eye(3), point)
    run(ctl, 2000)
    cam = ctl.robot.frame_pose("d435_head_motor")
    direction = (point - cam.translation) / np.linalg.norm(point - cam.translation)
    assert np.degrees(np.arccos(np.clip(cam.rotation[:, 0] @ direction, -1, 1))) < 0.1


def test_floating_base_centauro_moves_its_arms_with_wheels_held() -> None:
    from cartesio_cli.session import Session

    session = Session.build("stacks/centauro.yaml")
    wheels = [session.robot.frame_pose(f"contact_{i}") for i in range(1, 5)]
    hands = [session.robot.frame_pose(f) for f in ("arm1_8", "arm2_8")]
    session.loop.run(3.0)
    robot = session.robot
    for i, before in enumerate(wheels, start=1):
        after = robot.frame_pose(f"contact_{i}")
        assert np.linalg.norm(pin.log6(after.actInv(before)).vector) < 1e-7
    moved = [
        robot.frame_pose(f).translation - h.translation
        for f, h in zip(("arm1_8", "arm2_8"), hands, strict=True)
    ]
    np.testing.assert_allclose(moved[0], [0.0, -0.05, -0.15], atol=1e-5)
    np.testing.assert_allclose(moved[1], [0.0, 0.05, -0.15], atol=1e-5)
    assert not np.allclose(robot.q[:7], robot.q_home[:7])  # the floating base took part
    assert session.loop.stats.position_violations == session.loop.stats.velocity_violations == 0


def test_math_of_tasks_operators_build_the_same_hierarchy() -> None:
    reach = Cartesian("Reach", "panda_hand_tcp", lambda_=0.05)
    problem = (reach % [0, 1, 2]) / (0.5 * Postural(lambda_=0.01)) << JointLimits()
    assert isinstance(problem, Problem)
    assert [[t.label for t in lv.tasks] for lv in problem.levels] == [["Reach"], ["Postural"]]
    assert problem.levels[0].tasks[0].indices == [0, 1, 2]
    assert problem.levels[1].tasks[0].weight == 0.5
    assert [c.type for c in problem.constraints] == ["JointLimits"]
    summed = reach + Postural()
    assert [t.label for t in summed.tasks] == ["Reach", "Postural"]
