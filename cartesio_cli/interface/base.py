"""``CartesianInterface``: the uniform API every controller implementation offers.

Per task (through handles from :meth:`CartesianInterface.get_task`): pose, velocity and
waypoint references, abort, task state, base link, control mode, activation, lambda,
weight and reference limits. Globally: :meth:`update` (references then solve, once per
control period), :meth:`reset`, :meth:`get_task_list`, :meth:`get_solution`.

In-process calls take effect at the next :meth:`update`; a runtime that drives the loop in
another thread queues them (the API is not thread-safe on its own).
"""

from __future__ import annotations

import time as _time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.faults import FaultLog
from cartesio_cli.interface.clock import reached
from cartesio_cli.interface.handles import TaskHandle, make_handle
from cartesio_cli.interface.planning import InlinePlanner, Planner
from cartesio_cli.robot.collision import Obstacle
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.solver.hqp import HqpResult
from cartesio_cli.stack.problem import Problem
from cartesio_cli.stack.shapes import MAX_RUNTIME_OBSTACLES, moved
from cartesio_cli.tasks.base import Task


@dataclass(frozen=True)
class Hierarchy:
    """What a controller solves, for tools (``cartesio check``, run summaries): the tasks of
    each priority level (highest first), the equality constraints, and the bounds and the
    inequality constraints (collision avoidance) by ``(label, type)``."""

    levels: list[list[Task]]
    equalities: list[Task] = field(default_factory=list)
    bounds: list[tuple[str, str]] = field(default_factory=list)
    inequalities: list[tuple[str, str]] = field(default_factory=list)

    def tasks(self) -> list[Task]:
        """Every task, levels first, then the equalities."""
        return [task for level in self.levels for task in level] + list(self.equalities)


class CartesianInterface(ABC):
    """Base class of controller implementations (see :mod:`cartesio_cli.controllers`).

    Subclasses build their tasks, call :meth:`_register_tasks`, and implement :meth:`solve`.
    """

    name: ClassVar[str] = "base"

    def __init__(self, robot: RobotModel, problem: Problem, dt: float) -> None:
        self.robot = robot
        self.problem = problem
        self.dt = dt
        self.time = 0.0
        self._handles: dict[str, TaskHandle] = {}
        self.last_result = HqpResult(np.zeros(robot.nv))
        # Joint torques of the last tick, for controllers that compute them (else None).
        self.last_torque: np.ndarray | None = None
        self.faults = FaultLog()  # the loop gives every controller it runs its own log
        # Plans waypoint trajectories (at once offline; a runner installs a worker thread).
        self.planner: Planner = InlinePlanner()
        # Advances the control loop by one tick when nothing else drives it (offline runs):
        # then wait_reach() waits in control time instead of wall-clock time.
        self.driver: Callable[[], object] | None = None
        self._obstacles: dict[str, Obstacle] = {}  # run-time obstacles, by name

    def _register_tasks(self, tasks: dict[str, Task]) -> None:
        for label, task in tasks.items():
            handle = make_handle(self, task)
            self._handles[label] = handle
            if task.name != label:
                self._handles.setdefault(task.name, handle)

    # ------------------------------------------------------------------ tasks
    def get_task(self, name: str) -> TaskHandle:
        """The handle of a task by label or name (typed by kind: Cartesian, Com, ...)."""
        try:
            return self._handles[name]
        except KeyError:
            raise unknown_name_error("task", name, self.get_task_list()) from None

    def get_task_list(self) -> list[str]:
        """Every task's name, in stack order."""
        seen: dict[str, None] = {}
        for handle in self._handles.values():
            seen.setdefault(handle.name, None)
        return list(seen)

    def get_task_types(self) -> dict[str, str]:
        """Task name -> kind (Cartesian, Com, Postural, Gaze, Subtask)."""
        return {name: self._handles[name].kind for name in self.get_task_list()}

    # ------------------------------------------------------------------ loop
    def update(self, time: float, period: float) -> HqpResult:
        """Advance every task's reference to ``time`` and solve (the model must be updated)."""
        self.time = time
        for handle in self._unique_handles():
            try:
                handle.update(time, period)
            except Exception as exc:  # a library failure on odd input: that task holds
                self._task_fault(handle, exc)
        self.last_result = self.solve()
        return self.last_result

    def _task_fault(self, handle: TaskHandle, exc: Exception) -> None:
        """A task's reference generation failed: count it, and hold where the robot is."""
        self.faults.record(f"task '{handle.name}'", exc)
        try:
            handle.reset()
        except Exception as again:  # cannot even hold: leave the task out of the problem
            self.faults.record(f"task '{handle.name}' (holding)", again)
            handle.task.active = False

    @abstractmethod
    def solve(self) -> HqpResult:
        """Joint velocities for the current references and robot state."""

    @abstractmethod
    def hierarchy(self) -> Hierarchy:
        """The tasks by priority level, the equalities and the bounds this controller solves."""

    def get_solution(self) -> np.ndarray:
        """The joint velocities of the last :meth:`update`."""
        return self.last_result.x.copy()

    def reset(self) -> None:
        """Every task holds the robot's current state (references = current poses)."""
        for handle in self._unique_handles():
            handle.reset()

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``condition()`` holds, at most ``timeout`` seconds; True if it did."""
        if self.driver is not None:
            end = self.time + timeout
            while not condition():
                if reached(self.time, end):
                    return False
                self.driver()
            return True
        deadline = _time.monotonic() + timeout
        while not condition():
            if _time.monotonic() >= deadline:
                return False
            _time.sleep(min(self.dt, 0.001))
        return True

    # ------------------------------------------------------------------ environment
    def add_obstacle(self, shape: Obstacle) -> None:
        """Avoid one more obstacle from now on (collision items with no ``obstacles`` list).

        Its name must be new: neither a run-time obstacle's nor a ``scene:`` object's or an
        ``environment`` shape's of the stack (those are the stack's, fixed)."""
        if shape.name in self._obstacles:
            raise CartesioError(
                f"obstacle '{shape.name}' exists already (update_obstacle moves it)"
            )
        if shape.name in self.fixed_obstacle_names():
            raise CartesioError(
                f"obstacle name '{shape.name}' is taken by the stack's scene or environment"
            )
        if len(self._obstacles) >= MAX_RUNTIME_OBSTACLES:
            raise CartesioError(
                f"too many run-time obstacles (at most {MAX_RUNTIME_OBSTACLES}): remove some"
            )
        self._obstacles[shape.name] = shape
        self._obstacles_changed()

    def update_obstacle(self, name: str, pose: Any) -> None:
        """Move a run-time obstacle to a scene ``pose`` (``[x, y, z]``, ``+ rpy`` or
        ``+ [qw, qx, qy, qz]``); its shape stays."""
        self._obstacles[name] = moved(self._obstacle(name), pose, f"obstacle '{name}' pose")
        self._obstacles_changed()

    def remove_obstacle(self, name: str) -> None:
        """Stop avoiding a run-time obstacle."""
        self._obstacle(name)
        del self._obstacles[name]
        self._obstacles_changed()

    def get_obstacles(self) -> list[Obstacle]:
        """The run-time obstacles, in the order they were added."""
        return list(self._obstacles.values())

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Replace every run-time obstacle (a controller taking over from another)."""
        self._obstacles = {o.name: o for o in obstacles}
        self._obstacles_changed()

    def fixed_obstacle_names(self) -> set[str]:
        """Names of the stack's own obstacles (none unless a collision item avoids some)."""
        return set()

    def _obstacle(self, name: str) -> Obstacle:
        try:
            return self._obstacles[name]
        except KeyError:
            raise unknown_name_error("obstacle", name, list(self._obstacles)) from None

    def _obstacles_changed(self) -> None:
        """Hand the run-time obstacles to whatever avoids them (implementations)."""
        return None

    # ------------------------------------------------------------------ safety
    def safety_status(self) -> list[str]:
        """What each safety rule (collision, singularity, joint-limit margin) does at the
        last tick, one sentence per rule that acts; empty when none does."""
        return []

    def collision_witnesses(self) -> list[dict[str, Any]]:
        """The closest pairs of the collision items at the last tick (link names, distance,
        witness points in the world), for faces that draw them."""
        return []

    def _unique_handles(self) -> list[TaskHandle]:
        return list({id(h): h for h in self._handles.values()}.values())
