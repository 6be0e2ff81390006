"""Gaze task: point the x axis of a link (e.g. a camera or the head) at a target point."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Reference, TaskKind
from cartesio_cli.tasks.base import builtin_type
from cartesio_cli.tasks.link import LinkTask, link_keys


class GazeTask(LinkTask):
    """Two angular rows: rotate the link's x axis onto the direction of the target point.

    The reference is a pose in the base frame whose translation is the point to look at
    (as in CartesI/O); rotations about the gaze axis are left free.
    """

    kind = TaskKind.GAZE
    full_size = 2

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.reference = pin.SE3.Identity()
        self.reset_reference()
        self.velocity_reference = np.zeros(6)

    def reset_reference(self) -> None:
        pose = self.current_pose()
        self.reference = pin.SE3(np.eye(3), pose.translation + pose.rotation[:, 0])

    def compute(self) -> None:
        pose = self.current_pose()
        axis = pose.rotation[:, 0]
        to_target = self.reference.translation - pose.translation
        distance = np.linalg.norm(to_target)
        direction = to_target / distance if distance > 1e-9 else axis
        cross = np.cross(axis, direction)
        angle = np.arctan2(np.linalg.norm(cross), float(axis @ direction))
        rot_err = cross / np.linalg.norm(cross) * angle if angle > 1e-12 else np.zeros(3)
        # The two directions orthogonal to the gaze axis (the link's y and z axes).
        plane = pose.rotation[:, 1:].T
        jac = self.robot.jacobian(self.distal_id, self.base_id)[3:]
        self.J[:] = plane @ jac
        self.e[:] = plane @ rot_err


TASK_TYPE = builtin_type(
    GazeTask,
    Reference.GAZE,
    keys=link_keys(
        "the link whose x axis looks at the target", "the frame the target point is expressed in"
    ),
    summary="point a link's x axis at a target point",
)
