"""Postural task: joint positions towards a reference posture."""

from __future__ import annotations

import numpy as np

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Reference, TaskKind
from cartesio_cli.tasks.base import Task, builtin_type, floating_base_mask


class PosturalTask(Task):
    """One row per joint (size nv); the error is ``q_ref ⊖ q`` on the configuration manifold.

    On a floating-base robot the six base rows are left out unless named in
    ``enabled_joints`` (a posture should not pull the base back to where it started).
    """

    kind = TaskKind.POSTURAL
    constant_jacobian = True  # the identity

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        self.full_size = robot.nv
        super().__init__(spec, robot)
        self.J[:] = np.eye(robot.nv)
        self.reference = robot.q.copy()
        self.velocity_reference = self.v_ff  # the feed-forward, written by the interface

    def _select_rows(self) -> np.ndarray:
        mask = self._select_columns()
        if mask is None:
            mask = np.ones(self.robot.nv, dtype=bool)
            if self.robot.floating_base:
                mask &= ~floating_base_mask(self.robot)
        return np.flatnonzero(mask)

    def _weights(self) -> np.ndarray:
        w = self.spec.weight
        if not isinstance(w, dict):
            return super()._weights()
        full = np.ones(self.robot.nv)
        for joint, value in w.items():
            full[self._joint_indices([joint], "weight")[0]] = value
        return full[self.rows]

    def reset_reference(self) -> None:
        self.reference = self.robot.q.copy()
        self.velocity_reference[:] = 0.0

    def compute(self) -> None:
        self.e[:] = self.robot.difference(self.robot.q, self.reference)


TASK_TYPE = builtin_type(
    PosturalTask,
    Reference.POSTURE,
    rows_are_joints=True,
    summary="joint positions towards a reference posture",
)
