"""Build task objects from their specs, checked against a robot."""

from __future__ import annotations

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.tasks.gaze import GazeTask
from cartesio_cli.tasks.limits import (
    BoundConstraint,
    JointLimitsConstraint,
    VelocityLimitsConstraint,
)
from cartesio_cli.tasks.postural import PosturalTask
from cartesio_cli.tasks.subtask import Subtask
from cartesio_cli.tasks.wheels import SteeringTask, WheelRollingTask

TASK_CLASSES: dict[str, type[Task]] = {
    "Cartesian": CartesianTask,
    "Com": ComTask,
    "Postural": PosturalTask,
    "Gaze": GazeTask,
    "WheelRolling": WheelRollingTask,
    "CentauroSteering": SteeringTask,
}
BOUND_CLASSES: dict[str, type[BoundConstraint]] = {
    "JointLimits": JointLimitsConstraint,
    "VelocityLimits": VelocityLimitsConstraint,
}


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
        if spec.type == "Subtask":
            assert spec.subtask_of is not None
            parent = self.task(self.specs[spec.subtask_of])
            made: Task = Subtask(spec, self.robot, parent)
        elif spec.type in TASK_CLASSES:
            made = TASK_CLASSES[spec.type](spec, self.robot)
        else:
            raise spec.error(f"a {spec.type} is a bound constraint, not a task", "type")
        self.tasks[spec.label] = made
        return made

    def bound(self, spec: TaskSpec) -> BoundConstraint:
        """The bound constraint object for a JointLimits/VelocityLimits spec."""
        return BOUND_CLASSES[spec.type](spec, self.robot)
