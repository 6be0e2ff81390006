"""Task and constraint maths: Jacobians, errors and bounds for the velocity-level IK."""

from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.tasks.factory import TaskFactory
from cartesio_cli.tasks.gaze import GazeTask
from cartesio_cli.tasks.limits import BoundConstraint
from cartesio_cli.tasks.postural import PosturalTask
from cartesio_cli.tasks.subtask import Subtask

__all__ = [
    "BoundConstraint",
    "CartesianTask",
    "ComTask",
    "GazeTask",
    "PosturalTask",
    "Subtask",
    "Task",
    "TaskFactory",
]
