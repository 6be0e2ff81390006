"""``wheeled``: wheeled-legged motion for CENTAURO (the paper's "Centauro Wheeled Motion").

A second :class:`~cartesio_cli.interface.base.CartesianInterface` implementation, loaded by
name at run time (``load_controller("wheeled", problem)``). Its stack (see
``stacks/centauro_wheeled.yaml``) controls

* the waist (pelvis) pose w.r.t. the world — realised by rolling and steering the wheels:
  every wheel obeys a pure-rolling, no-side-slip constraint (``WheelRolling``, with the wheel
  spin joints as IK variables) and its ankle yaw turns it towards where it has to go
  (``CentauroSteering``);
* the wheel positions w.r.t. the waist (the support polygon);
* the end-effectors w.r.t. the waist.

The hierarchy is solved exactly like :class:`~cartesio_cli.controllers.ik.IkController`
(one QP per level, higher levels as equalities); what is specific is that the steering
tasks are fed the velocity each wheel must have for the motion the waist task asks for in
this tick (its reference velocity plus its error correction), so the wheels turn first and
the waist follows as soon as rolling allows it, instead of waiting for a motion that the
no-slip constraint forbids.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import Problem
from cartesio_cli.stack.registry import TaskKind
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.wheels import SteeringTask, WheelRollingTask

__all__ = ["WheeledController"]


class WheeledController(IkController):
    """Hierarchical IK with wheel rolling/steering tasks and waist-driven steering.

    Needs a floating-base robot and at least one ``WheelRolling`` task. The *waist* task is
    the Cartesian task of the floating-base link w.r.t. the world (``Waist`` in the stack);
    without one the steering follows the wheels' own last motion.
    """

    name = "wheeled"

    def __init__(self, robot: RobotModel, problem: Problem, dt: float = 0.001) -> None:
        if not robot.floating_base:
            raise CartesioError("the wheeled controller needs a floating-base robot")
        if not any(s.type == TaskKind.WHEEL_ROLLING for s in problem.all_tasks()):
            raise CartesioError(
                "the wheeled controller needs a stack with WheelRolling tasks "
                "(e.g. stacks/centauro_wheeled.yaml): load it with "
                "load_controller('wheeled', problem)",
                file=problem.source,
            )
        super().__init__(robot, problem, dt)
        self.rolling = [t for t in self.tasks.values() if isinstance(t, WheelRollingTask)]
        self.steering = [t for t in self.tasks.values() if isinstance(t, SteeringTask)]
        self.waist = self._waist_task()
        if self.waist is not None:
            for steering in self.steering:
                steering.velocity_source = self._wheel_velocity_source(steering, self.waist)

    def _waist_task(self) -> CartesianTask | None:
        """The Cartesian task of the floating-base link w.r.t. the world, if any."""
        model = self.robot.model
        for task in self.tasks.values():
            if (
                isinstance(task, CartesianTask)
                and task.base_link == "world"
                and int(model.frames[task.distal_id].parentJoint) == 1
            ):
                return task
        return None

    def _wheel_velocity_source(self, steering: SteeringTask, waist: CartesianTask) -> Any:
        """The velocity a wheel centre must have this tick: moving rigidly with the twist the
        waist task asks for (reference velocity plus error correction), plus the reference
        velocity of the wheel's position task w.r.t. the waist, if there is one. (That
        task's error correction is left out: it is the legs' business, and at low speed it
        would make the heading noisy.)"""
        robot = self.robot
        relative = self._wheel_position_task(steering, waist.distal_link)
        rows = waist.rows

        def source(dt: float, tick: int) -> np.ndarray | None:
            if not waist.active:
                return None
            waist.refresh(tick)
            twist = np.zeros(6)
            gain = waist.lambda_ / dt
            twist[rows] = waist.v_ff[rows] + gain * waist.gains[rows] * waist.e[rows]
            origin = robot.data.oMf[waist.distal_id]
            w, r = twist[3:], steering.wheel_centre() - origin.translation
            velocity = twist[:3] + np.array(
                [w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]]
            )
            if relative is not None and relative.active:
                feed_forward = np.zeros(3)
                moving = relative.rows[relative.rows < 3]
                feed_forward[moving] = relative.v_ff[moving]
                velocity = velocity + origin.rotation @ feed_forward
            return velocity

        return source

    def _wheel_position_task(self, steering: SteeringTask, waist_link: str) -> CartesianTask | None:
        """A position task of the wheel (or a frame between steering and wheel) in the waist."""
        model = self.robot.model
        joints = {steering.wheel.spin_joint, steering.steering_joint}
        for task in self.tasks.values():
            if isinstance(task, CartesianTask) and task.base_link == waist_link:
                joint = model.names[int(model.frames[task.distal_id].parentJoint)]
                if joint in joints and set(task.rows.tolist()) & {0, 1}:
                    return task
        return None

    # ------------------------------------------------------------------ diagnostics
    def contact_velocities(self) -> dict[str, np.ndarray]:
        """Per wheel, the contact-point velocity [rolling, lateral] of the last solution."""
        x = self.last_result.x
        return {task.params.wheel_name: task.J @ x for task in self.rolling}

    def steering_errors(self) -> dict[str, float]:
        """Per wheel, |steering target - steering angle| at the last solve (rad)."""
        return {task.params.wheel_name: task.heading_error for task in self.steering}
