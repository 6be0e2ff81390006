"""Timed targets from a stack's ``targets:`` section, sent through the task handles.

Each entry moves a task from where it is at time ``at`` to a target: with ``time`` > 0 along
a rest-to-rest waypoint trajectory of that duration, otherwise through the task's
jerk-limited online filter::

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

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.interface.clock import reached
from cartesio_cli.interface.handles import PosturalHandle, ReferenceHandle, TaskHandle

_KEYS = ("position", "position_offset", "rpy", "quaternion", "time", "at", "joints")


@dataclass
class _Target:
    handle: TaskHandle
    at: float
    duration: float
    raw: dict[str, Any]
    started: bool = False


def _vector(name: str, raw: dict[str, Any], key: str, size: int) -> np.ndarray | None:
    if key not in raw:
        return None
    value = raw[key]
    if not (
        isinstance(value, list)
        and len(value) == size
        and all(rules.is_real(x) and math.isfinite(x) for x in value)
    ):
        raise CartesioError(
            f"targets: '{key}' must be a list of {size} finite numbers, got {value!r}", task=name
        )
    return np.asarray(value, dtype=float)


def target_pose(name: str, current: pin.SE3, raw: dict[str, Any]) -> pin.SE3:
    """The pose a target entry asks for, starting from ``current``."""
    target = current.copy()
    position = _vector(name, raw, "position", 3)
    offset = _vector(name, raw, "position_offset", 3)
    rpy = _vector(name, raw, "rpy", 3)
    quat = _vector(name, raw, "quaternion", 4)
    if position is not None:
        target.translation = position
    if offset is not None:
        target.translation = current.translation + offset
    if rpy is not None:
        target.rotation = pin.rpy.rpyToMatrix(rpy)
    if quat is not None:
        unit = rules.quaternion(quat, "targets: quaternion [x, y, z, w]", task=name)
        target.rotation = rules.rotation_of(unit)
    return target


class TargetSchedule:
    """Starts each target of a stack at its time, through the controller's task handles."""

    def __init__(self, ci: CartesianInterface, targets: dict[str, dict[str, Any]]) -> None:
        self.targets: list[_Target] = []
        for label, raw in targets.items():
            handle = ci.get_task(label)
            for key in raw:
                if key not in _KEYS:
                    raise CartesioError(
                        f"targets: unknown key '{key}' (known: {', '.join(_KEYS)})", task=label
                    )
            at, duration = float(raw.get("at", 0.0)), float(raw.get("time", 0.0))
            if at < 0 or duration < 0:
                raise CartesioError("targets: 'at' and 'time' must be >= 0", task=label)
            if isinstance(handle, ReferenceHandle):
                target_pose(label, handle.get_pose_reference()[0], raw)  # validate now
            elif not isinstance(handle, PosturalHandle):
                raise CartesioError(
                    f"targets are not supported for {handle.kind} tasks", task=label
                )
            self.targets.append(_Target(handle, at, duration, raw))

    def update(self, time: float) -> None:
        """Send the targets due at ``time``."""
        for target in self.targets:
            if not target.started and reached(time, target.at):
                target.started = True
                self._start(target)

    @staticmethod
    def _start(target: _Target) -> None:
        handle = target.handle
        if isinstance(handle, PosturalHandle):
            handle.set_reference_posture(dict(target.raw.get("joints", {})))
            return
        assert isinstance(handle, ReferenceHandle)
        goal = target_pose(handle.name, handle.get_pose_reference()[0], target.raw)
        if target.duration > 0:
            handle.set_waypoints([(target.duration, goal)])
        else:
            handle.set_pose_reference(goal)
