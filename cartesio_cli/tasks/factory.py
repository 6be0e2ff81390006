"""Build task objects from their specs, checked against a robot (classes from the registry)."""

from __future__ import annotations

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Role
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.limits import BoundConstraint


class TaskFactory:
    """Creates each task once (subtasks share their parent's instance)."""

    def __init__(self, robot: RobotModel, specs: dict[str, TaskSpec]) -> None:
        self.robot = robot
        self.specs = specs
        self.tasks: dict[str, Task] = {}

    def task(self, spec: TaskSpec) -> Task:
        """The task object for ``spec`` (created on first use)."""
        if spec.label in self.tasks:
            return self.tasks[spec.label]
        record = spec.task_type
        if record.role is not Role.TASK:
            raise spec.error(f"a {spec.type} is a bound constraint, not a task", "type")
        if record.parent_key is not None:
            parent = self.task(self.specs[spec.params[record.parent_key]])
            made: Task = record.implementation(spec, self.robot, parent)
        else:
            made = record.implementation(spec, self.robot)
        self.tasks[spec.label] = made
        return made

    def bound(self, spec: TaskSpec) -> BoundConstraint:
        """The bound constraint object of a bound-type spec (joint or velocity limits)."""
        made: BoundConstraint = spec.task_type.implementation(spec, self.robot)
        return made
