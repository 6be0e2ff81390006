"""Sessions on the MuJoCo backend: stack scene objects, closed loop, bad scene errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_HAND_STACK

from cartesio_cli.errors import CartesioError
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

PANDA = {
    **PANDA_HAND_STACK,
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.1},
    "scene": [{"name": "cube", "type": "box", "size": [0.05, 0.05, 0.05], "mass": 0.2,
               "pose": [0.5, 0.3, 0.025, 1, 0, 0, 0]}],
}  # fmt: skip


def test_stack_scene_objects_and_closed_loop_tracking() -> None:
    session = Session.build(problem_from_dict(PANDA), backend="mujoco", feedback=True)
    hand = session.controller.get_task("Hand")
    start = hand.get_current_pose()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.05, 0.0, -0.05]))
    hand.set_pose_reference(goal)
    session.run(2.0)
    measured = session.backend.body_pose("panda_hand_tcp")  # type: ignore[attr-defined]
    assert np.linalg.norm(measured.translation - goal.translation) < 5e-3
    cube = session.backend.object_poses()["cube"]  # type: ignore[attr-defined]
    assert abs(cube.translation[2] - 0.025) < 2e-3  # resting on the floor where it was put


def test_a_bad_scene_object_is_a_clear_error() -> None:
    bad = {**PANDA, "scene": [{"name": "cube", "type": "sphere", "size": [1, 1, 1]}]}
    with pytest.raises(CartesioError, match="MuJoCo scene") as info:
        Session.build(problem_from_dict(bad), backend="mujoco")
    assert "sphere" in info.value.format()
