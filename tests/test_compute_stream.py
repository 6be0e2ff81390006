"""A pose stream costs what no stream costs when its target does not change (issue #16).

A client streaming an unchanged pose (teleoperation, a ROS topic at a fixed rate) must not
re-plan the task's Ruckig filter every tick: the work per tick is counted (moves planned,
filter steps), never timed. A changed target is still planned at once.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_HAND_STACK, controller

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.handles import CartesianHandle, PointHandle

DT = 1e-3


def _panda() -> tuple[IkController, CartesianHandle]:
    ctl = controller("panda", PANDA_HAND_STACK, DT)
    hand = ctl.get_task("Hand")
    assert isinstance(hand, CartesianHandle)
    return ctl, hand


class _Counted:
    """A controller run on the kinematic model, counting its hand filter's plans and steps."""

    def __init__(self) -> None:
        self.ctl, self.hand = _panda()
        self.q = self.ctl.robot.q.copy()
        self.ticks = 0
        self.steps = 0
        filt = self.hand._filter
        step = filt.step

        def counted_step() -> pin.SE3:
            self.steps += 1
            return step()

        filt.step = counted_step  # type: ignore[method-assign]

    @property
    def plans(self) -> int:
        return self.hand._filter.plans

    def tick(self, stream: pin.SE3 | None = None) -> None:
        if stream is not None:
            self.hand.set_pose_reference(stream)
        robot = self.ctl.robot
        robot.update(self.q)
        self.ticks += 1
        x = self.ctl.update(self.ticks * DT, DT).x
        self.q = robot.integrate(self.q, x, DT)


def _goal(hand: CartesianHandle, dz: float = -0.05) -> pin.SE3:
    pose = hand.get_current_pose()
    return pin.SE3(pose.rotation, pose.translation + np.array([0.03, 0.0, dz]))


def test_an_unchanged_stream_plans_and_steps_as_often_as_no_stream() -> None:
    once, streamed = _Counted(), _Counted()
    goal = _goal(once.hand)
    once.hand.set_pose_reference(goal)
    for _ in range(1500):  # the move, then holding at the goal
        once.tick()
        streamed.tick(stream=pin.SE3(goal))  # a new object each tick, as decoded from a topic
    assert once.plans == streamed.plans  # the stream's first pose only
    assert 0 < once.steps == streamed.steps < 1500  # the filter rests once there
    assert once.hand.get_task_state() == streamed.hand.get_task_state() == "online"
    np.testing.assert_array_equal(once.q, streamed.q)  # the same motion, to the last bit
    resting = streamed.plans, streamed.steps
    for _ in range(200):
        streamed.tick(stream=goal)
    assert (streamed.plans, streamed.steps) == resting


def test_a_changed_target_is_planned_every_time_it_changes() -> None:
    run = _Counted()
    goal = _goal(run.hand)
    run.hand.set_pose_reference(goal)
    before = run.plans
    for k in range(1, 51):
        moved = pin.SE3(goal.rotation, goal.translation + np.array([0.0, 0.0, 1e-4 * k]))
        run.tick(stream=moved)
    assert run.plans == before + 50
    # One ulp is a change too: the comparison is exact.
    nudged = pin.SE3(moved.rotation, np.nextafter(moved.translation, np.inf))
    run.tick(stream=nudged)
    assert run.plans == before + 51


def test_a_resent_target_is_still_refused_outside_position_mode() -> None:
    ctl, hand = _panda()
    goal = _goal(hand)
    hand.set_pose_reference(goal)
    hand.set_control_mode("disabled")
    with pytest.raises(CartesioError, match="position mode"):
        hand.set_pose_reference(goal)


def test_an_unchanged_point_stream_is_not_planned_again() -> None:
    ctl = controller(
        "g1",
        {
            "stack": [["Com"], ["Postural"]],
            "Com": {"type": "Com", "lambda": 0.1},
            "Postural": {"type": "Postural", "lambda": 0.01},
        },
        DT,
    )
    com = ctl.get_task("Com")
    assert isinstance(com, PointHandle)
    target = com.get_current_position() + np.array([0.0, 0.0, -0.02])
    com.set_position_reference(target)
    plans = com._filter.plans
    for _ in range(20):
        com.set_position_reference(target.tolist())
    assert com._filter.plans == plans
