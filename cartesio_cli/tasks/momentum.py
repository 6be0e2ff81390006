"""Centroidal angular momentum task (CartesI/O's ``AngularMomentum``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Reference, TaskKind
from cartesio_cli.tasks.base import Task, builtin_type

ANGULAR = slice(3, 6)  # the angular rows of Pinocchio's centroidal momentum (linear first)


class AngularMomentumTask(Task):
    r"""The whole body's angular momentum about its centre of mass, world axes, towards a
    reference ``L_ref`` (zero: no spinning).

    ``L = A_g,ω(q) v`` with ``A_g,ω`` the angular rows of the centroidal momentum matrix
    (Pinocchio's ``computeCentroidalMap``). On the velocity IK the rows are ``A_g,ω v =
    L_ref``; on the acceleration controller they damp the momentum::

        A_g,ω q̈ = K_d (L_ref − A_g,ω v) − Ȧ_g,ω v

    (``K_d = lambda2 / dt``). At the level of the centre of mass it keeps a saturated centre
    of pressure from being made up by spinning the upper body, which the hierarchy would
    otherwise do until the joints run out of range.
    """

    kind = TaskKind.ANGULAR_MOMENTUM
    full_size = 3

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.reference = self.v_ff  # L_ref (world axes), the rows' feed-forward
        # The drift Ȧ v on a data of its own: Pinocchio's pass would overwrite the
        # Jacobians the other rows of the tick were built from.
        self._data = robot.model.createData()

    def reset_reference(self) -> None:
        self.reference[:] = 0.0

    def compute(self) -> None:
        robot = self.robot
        self.J[:] = pin.computeCentroidalMap(robot.model, self._data, robot.q)[ANGULAR]
        self.e[:] = 0.0

    def drift(self, v: np.ndarray) -> np.ndarray:
        """``Ȧ_g,ω v`` at the robot's ``q`` and the velocity ``v``."""
        robot = self.robot
        pin.computeCentroidalMapTimeVariation(robot.model, self._data, robot.q, v)
        return self._data.dAg[ANGULAR] @ v


TASK_TYPE = builtin_type(
    AngularMomentumTask,
    Reference.NONE,
    summary="the whole body's angular momentum about its centre of mass (zero: no spinning)",
)
