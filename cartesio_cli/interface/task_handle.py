"""The per-task part of the :class:`CartesianInterface` API every task has: activation, gain,
weight and error (:class:`TaskHandle`); the control modes and states of moving references.

A handle lives in a :class:`HandleHost` (the controller): it reads the control time, the
robot model and the planner from there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.faults import FaultLog
from cartesio_cli.interface.planning import Planner
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.tasks.base import Task


class HandleHost(Protocol):
    """What a handle reads from the controller that owns it."""

    robot: RobotModel
    dt: float
    time: float
    faults: FaultLog
    planner: Planner

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``condition()`` holds, at most ``timeout`` seconds; True if it did."""
        ...


class ControlMode(StrEnum):
    """How a task is driven: pose references, twist references, or not at all."""

    POSITION = "position"
    VELOCITY = "velocity"
    DISABLED = "disabled"


class TaskState(StrEnum):
    """``reaching`` while a trajectory or target is under way, ``online`` otherwise."""

    ONLINE = "online"
    REACHING = "reaching"


DEFAULT_VELOCITY_TTL = 0.1
CONTROL_MODES = tuple(m.value for m in ControlMode)
LAMBDA_MAX = rules.LAMBDA_MAX
MAX_WEIGHT = rules.MAX_WEIGHT
#: Physical ranges of the reference limits, (linear, angular): m/s, m/s², m/s³; rad/s...
LIMIT_RANGES = {
    "velocity": ((1e-4, 10.0), (1e-4, 50.0)),
    "acceleration": ((1e-3, 1e3), (1e-3, 1e4)),
    "jerk": ((1e-2, 1e5), (1e-2, 1e6)),
}


#: Public handle methods outside the task API (interface/task_api.py): the interface calls
#: them (every tick, on reset), or only in-process code reads them.
IN_PROCESS_ONLY = frozenset(
    {
        "update",
        "reset",
        "properties",
        "get_limits",
        "get_current_posture",
        # the control process's row writers (record/layout.py's RowEncoder.encode_live)
        "write_pose_row",
        "write_posture_row",
        "write_force_row",
    }
)


class TaskHandle:
    """What every task offers: activation, gain (lambda) and weight."""

    def __init__(self, ci: HandleHost, task: Task) -> None:
        self._ci = ci
        self.task = task
        self.name = task.name
        self.kind = task.spec.type  # the stack's type name

    def _error(self, message: str, **kw: Any) -> CartesioError:
        return CartesioError(message, task=self.name, **kw)

    # ------------------------------------------------------------------ properties
    def set_active(self, active: bool) -> None:
        """Include the task in the problem (``True``) or leave it out."""
        active = rules.boolean(active, "active", task=self.name)
        if active and not self.task.active:
            self.reset()  # re-enabled: hold where the robot is now, no jump
        self.task.active = bool(active)

    def get_active(self) -> bool:
        """Whether the task is part of the problem."""
        return self.task.active

    def set_lambda(self, value: float) -> None:
        """Fraction of the error corrected per control period, in [0, 1]."""
        self.task.lambda_ = rules.number(value, "lambda", 0.0, LAMBDA_MAX, task=self.name)

    def get_lambda(self) -> float:
        """The task's gain."""
        return self.task.lambda_

    def set_weight(self, weight: float | Sequence[float]) -> None:
        """Scalar or per-row weight (soft priority inside the level), >= 0."""
        rows = len(self.task.rows)
        what = f"weight (a number or {rows} numbers in [0, {MAX_WEIGHT:g}])"
        if isinstance(weight, list | tuple | np.ndarray):
            values = rules.sequence(weight, what, rows, rows, task=self.name)
        else:
            values = [weight] * rows
        w = np.array([rules.number(x, what, 0.0, MAX_WEIGHT, task=self.name) for x in values])
        self.task.weights = w

    def get_weight(self) -> np.ndarray:
        """Per-row weights."""
        return self.task.weights.copy()

    def get_task_error(self) -> np.ndarray:
        """The selected rows of the task error at the last solve."""
        return self.task.e[self.task.rows].copy()

    def properties(self) -> dict[str, Any]:
        """A summary of the task's settings (for tools and the ROS API)."""
        return {
            "name": self.name,
            "type": self.kind,
            "active": self.get_active(),
            "lambda": self.get_lambda(),
            "weight": self.get_weight().tolist(),
            "size": len(self.task.rows),
        }

    # ------------------------------------------------------------------ per tick
    def update(self, time: float, dt: float) -> None:
        """Write this tick's reference into the task (override in subclasses)."""

    def reset(self) -> None:
        """Hold the current state: the reference becomes the current pose/posture."""
        self.task.reset_reference()
