"""Timed targets from a stack's ``targets:`` section, turned into smooth task references.

Each entry moves a task's reference from where it is at time ``at`` to a target reached
``time`` seconds later, along a rest-to-rest :class:`WaypointTrajectory`::

    targets:
      LeftArm: {position_offset: [0, -0.05, -0.15], time: 2.0}   # relative, base frame
      RightArm: {position: [0.6, -0.2, 0.9], rpy: [0, 1.57, 0], time: 3.0, at: 1.0}
      Com: {position_offset: [0.02, 0, 0], time: 1.0}
      Postural: {joints: {j_arm1_4: -1.8}}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import close_matches
from cartesio_cli.interface.trajectory import WaypointTrajectory
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.tasks.gaze import GazeTask
from cartesio_cli.tasks.postural import PosturalTask

_KEYS = {"position", "position_offset", "rpy", "quaternion", "time", "at", "joints"}


@dataclass
class _Target:
    task: Task
    at: float
    duration: float
    raw: dict[str, Any]
    trajectory: WaypointTrajectory | None = None
    started: bool = False


def _vector(spec: TaskSpec, raw: dict[str, Any], key: str, size: int) -> np.ndarray | None:
    if key not in raw:
        return None
    value = raw[key]
    if not (
        isinstance(value, list)
        and len(value) == size
        and all(isinstance(x, int | float) and math.isfinite(x) for x in value)
    ):
        raise spec.error(f"targets: '{key}' must be a list of {size} finite numbers, got {value!r}")
    return np.asarray(value, dtype=float)


def _current_reference(task: Task) -> pin.SE3:
    """A task's reference as a pose (the CoM as a position with identity rotation)."""
    if isinstance(task, ComTask):
        return pin.SE3(np.eye(3), task.reference.copy())
    if isinstance(task, CartesianTask | GazeTask):
        return task.reference.copy()
    raise task.spec.error(f"targets are not supported for {task.kind} tasks")


class TargetSchedule:
    """Applies the ``targets`` of a stack to the controller's tasks as time goes on."""

    def __init__(self, tasks: dict[str, Task], targets: dict[str, dict[str, Any]]) -> None:
        self.targets: list[_Target] = []
        for label, raw in targets.items():
            task = tasks[label]
            for key in raw:
                if key not in _KEYS:
                    raise task.spec.error(
                        f"targets: unknown key '{key}'", suggestions=sorted(_KEYS)
                    )
            at, duration = float(raw.get("at", 0.0)), float(raw.get("time", 0.0))
            if at < 0 or duration < 0:
                raise task.spec.error("targets: 'at' and 'time' must be >= 0")
            self._target_pose(task, raw)  # validate now, not when it starts
            self.targets.append(_Target(task, at, duration, raw))

    @staticmethod
    def _target_pose(task: Task, raw: dict[str, Any]) -> pin.SE3 | None:
        spec = task.spec
        if isinstance(task, PosturalTask):
            joints = raw.get("joints", {})
            if not isinstance(joints, dict):
                raise spec.error("targets: 'joints' must map joint names to positions")
            for joint in joints:
                if joint not in task.robot.joint_names:
                    raise spec.error(
                        f"targets: unknown joint '{joint}'",
                        suggestions=close_matches(str(joint), task.robot.joint_names),
                    )
            return None
        current = _current_reference(task)
        position = _vector(spec, raw, "position", 3)
        offset = _vector(spec, raw, "position_offset", 3)
        rpy = _vector(spec, raw, "rpy", 3)
        quat = _vector(spec, raw, "quaternion", 4)
        target = current.copy()
        if position is not None:
            target.translation = position
        if offset is not None:
            target.translation = current.translation + offset
        if rpy is not None:
            target.rotation = pin.rpy.rpyToMatrix(rpy)
        if quat is not None:
            norm = float(np.linalg.norm(quat))
            if abs(norm - 1.0) > 1e-3:
                raise spec.error(f"targets: quaternion [x, y, z, w] is not unit (norm {norm:.4f})")
            target.rotation = pin.Quaternion(quat[3], *quat[:3]).normalized().matrix()
        return target

    def update(self, time: float) -> None:
        """Start the targets due at ``time`` and write the current references."""
        for target in self.targets:
            if time + 1e-12 < target.at:
                continue
            if not target.started:
                self._start(target, time)
            if target.trajectory is not None:
                pose, twist = target.trajectory.sample(time)
                self._write(target.task, pose, twist)

    def _start(self, target: _Target, time: float) -> None:
        target.started = True
        task = target.task
        if isinstance(task, PosturalTask):
            joints = target.raw.get("joints", {})
            model = task.robot.model
            for joint, value in joints.items():
                task.reference[model.joints[model.getJointId(joint)].idx_q] = float(value)
            return
        goal = self._target_pose(task, target.raw)
        assert goal is not None
        start = _current_reference(task)
        if target.duration <= 0:
            self._write(task, goal, np.zeros(6))
            return
        target.trajectory = WaypointTrajectory([(time + target.duration, goal)], start, time)

    @staticmethod
    def _write(task: Task, pose: pin.SE3, twist: np.ndarray) -> None:
        if isinstance(task, ComTask):
            task.reference = pose.translation.copy()
            task.velocity_reference[:] = twist[:3]
        elif isinstance(task, CartesianTask | GazeTask):
            task.reference = pose
            task.velocity_reference[:] = twist
