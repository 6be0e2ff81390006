"""Subtask: a subset of another task's rows, usable at its own priority."""

from __future__ import annotations

from cartesio_cli import validation as rules
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import Task, builtin_type


class Subtask(Task):
    """Rows ``indices`` of a parent task; shares the parent's Jacobian, error and reference."""

    kind = TaskKind.SUBTASK

    def __init__(self, spec: TaskSpec, robot: RobotModel, parent: Task) -> None:
        self.parent = parent
        self.full_size = parent.full_size
        super().__init__(spec, robot)
        # Share the parent's arrays: the parent fills them in place.
        self._share_parent_arrays()
        self._fills_level = False  # its J is the parent's

    def _share_parent_arrays(self) -> None:
        parent = self.parent
        self.J, self.e, self.v_ff, self.gains = parent.J, parent.e, parent.v_ff, parent.gains

    def compute(self) -> None:
        self.parent.refresh(self._tick)
        # The parent may have moved its Jacobian into its level's matrix (Task.bind).
        self._share_parent_arrays()


def _needs_indices(spec: TaskSpec) -> None:
    if spec.indices is None:
        raise spec.error("a Subtask needs 'indices'", "indices")


TASK_TYPE = builtin_type(
    Subtask,
    Reference.NONE,
    keys={"task": Key(rules.name, help="the label of the task whose rows it takes")},
    parent_key="task",
    check=_needs_indices,
    summary="some rows of another task, at their own priority",
)
