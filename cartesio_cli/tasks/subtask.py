"""Subtask: a subset of another task's rows, usable at its own priority."""

from __future__ import annotations

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.tasks.base import Task


class Subtask(Task):
    """Rows ``indices`` of a parent task; shares the parent's Jacobian, error and reference."""

    kind = "Subtask"

    def __init__(self, spec: TaskSpec, robot: RobotModel, parent: Task) -> None:
        self.parent = parent
        self.full_size = parent.full_size
        super().__init__(spec, robot)
        # Share the parent's arrays: the parent fills them in place.
        self.J, self.e, self.v_ff, self.gains = parent.J, parent.e, parent.v_ff, parent.gains

    def compute(self) -> None:
        self.parent.refresh(self._tick)
