"""Centre-of-mass task (world frame)."""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import Task, builtin_type


class ComTask(Task):
    """Position of the centre of mass in the world; rows x, y, z."""

    kind = TaskKind.COM
    full_size = 3

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.reference = robot.com()
        self.velocity_reference = self.v_ff  # the feed-forward, written by the interface
        # Added to the reference by feedback modules (e.g. a stabilizer); not commanded.
        self.reference_offset = np.zeros(3)

    def current_position(self) -> np.ndarray:
        """The centre of mass now (world)."""
        return self.robot.com()

    def reset_reference(self) -> None:
        self.reference = self.robot.com()
        self.velocity_reference[:] = 0.0

    def compute(self) -> None:
        self.J[:] = self.robot.com_jacobian()
        self.e[:] = self.reference + self.reference_offset - self.robot.com()


def _world_only(value: Any, key: str) -> str:
    if value != "world":
        raise CartesioError("a Com task is expressed in 'world' only")
    return "world"


TASK_TYPE = builtin_type(
    ComTask,
    Reference.POINT,
    keys={"base_link": Key(_world_only, "world", "always 'world' (CartesI/O accepts the key)")},
    summary="the centre of mass's position in the world",
)
