"""Building blocks of behaviour states: send a reference, wait for it, fail clearly.

Every helper either returns (the step is done) or raises :class:`BehaviourError` with a
message naming the task and what went wrong; the runner turns that into the behaviour's
failure transition. Waits are bounded: nothing here can hang.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.behave.robot import Robot
from cartesio_cli.errors import CartesioError

__all__ = [
    "BehaviourError",
    "BehaviourTimeoutError",
    "change_base_link",
    "hold",
    "load_controller",
    "move_by",
    "pose_error",
    "reach_pose",
    "reach_poses",
    "released",
    "rotation_between",
    "set_posture",
    "wait_for",
    "wait_reached",
    "yawed",
]

SETTLE = 2.0
"""Seconds a helper waits, beyond a motion's duration, for the robot to get there."""


class BehaviourError(CartesioError):
    """A step could not do its job: the behaviour takes its failure transition."""


class BehaviourTimeoutError(BehaviourError):
    """A step (or the whole behaviour) ran out of time."""


def _task(robot: Robot, task: str | Any) -> Any:
    return robot.task(task) if isinstance(task, str) else task


def pose_error(current: pin.SE3, target: pin.SE3) -> tuple[float, float]:
    """Position (m) and orientation (rad) distance between two poses."""
    position = float(np.linalg.norm(current.translation - target.translation))
    angle = float(np.linalg.norm(pin.log3(current.rotation.T @ target.rotation)))
    return position, angle


def wait_reached(robot: Robot, task: str | Any, timeout: float) -> None:
    """Wait until the task's reference has arrived (state ``online``)."""
    handle = _task(robot, task)
    if not robot.wait_until(lambda: str(handle.get_task_state()) == "online", timeout):
        raise BehaviourTimeoutError(
            f"still moving {timeout:g} s later (reference not arrived)", task=handle.name
        )


def reach_pose(
    robot: Robot,
    task: str | Any,
    pose: pin.SE3,
    duration: float,
    *,
    tolerance: float | None = 0.01,
    orientation_tolerance: float | None = None,
    timeout: float | None = None,
) -> tuple[float, float]:
    """Move a Cartesian task to ``pose`` (in its base link) in ``duration`` s, then wait
    until the task is there within ``tolerance`` (m; ``None``: do not check the position)
    and ``orientation_tolerance`` (rad; ``None``: do not check), at most ``timeout`` s after
    the motion ends (default :data:`SETTLE`). Returns the final (position, angle) errors.

    Raises :class:`BehaviourError` if the controller rejects the motion (too fast for the
    task's limits, wrong mode) and :class:`BehaviourTimeoutError` if the robot does not get
    there — typically because the pose is out of reach.
    """
    errors = reach_poses(
        robot,
        {task if isinstance(task, str) else task.name: pose},
        duration,
        tolerance=tolerance,
        orientation_tolerance=orientation_tolerance,
        timeout=timeout,
        handles=None if isinstance(task, str) else {task.name: task},
    )
    return next(iter(errors.values()))


def reach_poses(
    robot: Robot,
    targets: Mapping[str, pin.SE3],
    duration: float,
    *,
    tolerance: float | None = 0.01,
    orientation_tolerance: float | None = None,
    timeout: float | None = None,
    handles: Mapping[str, Any] | None = None,
) -> dict[str, tuple[float, float]]:
    """:func:`reach_pose` for several tasks moving together (e.g. two hands holding a box):
    all start at once and arrive after ``duration`` s. Returns the errors per task."""
    if not (math.isfinite(duration) and duration > 0):
        raise BehaviourError(f"a motion needs a positive duration, got {duration}")
    tasks = {name: (handles or {}).get(name) or robot.task(name) for name in targets}
    for name, pose in targets.items():
        try:
            tasks[name].set_waypoints([(float(duration), pose)])
        except CartesioError as exc:
            raise BehaviourError(exc.message, task=name) from None
    for handle in tasks.values():
        wait_reached(robot, handle, duration + SETTLE)

    def errors(name: str) -> tuple[float, float]:
        return pose_error(tasks[name].get_current_pose(), targets[name])

    def close_enough(name: str) -> bool:
        position, angle = errors(name)
        return (tolerance is None or position <= tolerance) and (
            orientation_tolerance is None or angle <= orientation_tolerance
        )

    settle = SETTLE if timeout is None else timeout
    if not robot.wait_until(lambda: all(close_enough(n) for n in targets), settle):
        name = next(n for n in targets if not close_enough(n))
        position, angle = errors(name)
        raise BehaviourTimeoutError(
            f"{position * 100:.1f} cm and {math.degrees(angle):.1f}° from the target "
            f"{settle:g} s after the motion (is it out of reach?)",
            task=name,
        )
    return {name: errors(name) for name in targets}


def move_by(
    robot: Robot,
    offsets: Mapping[str, Any],
    duration: float,
    *,
    tolerance: float | None = 0.01,
    orientation_tolerance: float | None = None,
    timeout: float | None = None,
) -> dict[str, tuple[float, float]]:
    """:func:`reach_poses` to each task's current reference moved by its offset (x, y, z in
    the task's base link, m), orientation kept: e.g. both hands up together."""
    targets = {}
    for name, offset in offsets.items():
        reference = robot.task(name).get_pose_reference()[0]
        targets[name] = pin.SE3(reference.rotation, reference.translation + offset)
    return reach_poses(
        robot,
        targets,
        duration,
        tolerance=tolerance,
        orientation_tolerance=orientation_tolerance,
        timeout=timeout,
    )


@contextmanager
def released(robot: Robot, tasks: Sequence[str]) -> Iterator[None]:
    """Deactivate ``tasks`` for the steps in the ``with`` block, then activate them again
    (an activated task holds where the robot is then): e.g. let held wheels roll."""
    handles = [robot.task(name) for name in tasks]
    for handle in handles:
        handle.set_active(False)
    try:
        yield
    finally:
        for handle in handles:
            handle.set_active(True)


def set_posture(
    robot: Robot,
    task: str | Any,
    joints: Mapping[str, float],
    *,
    settle: float = SETTLE,
    tolerance: float | None = None,
) -> dict[str, float]:
    """Change the postural reference of some joints and let the robot move for ``settle`` s.

    A posture is the lowest priority: the robot moves the joints only as far as the tasks
    above allow. With ``tolerance`` (rad) it must get within it, else the step fails.
    Returns how far each joint moved (rad).
    """
    handle = _task(robot, task)
    before = robot.joint_positions()
    try:
        handle.set_reference_posture(dict(joints))
    except CartesioError as exc:
        raise BehaviourError(exc.message, task=handle.name) from None

    def within() -> bool:
        now = robot.joint_positions()
        return all(abs(now[j] - float(v)) <= (tolerance or 0.0) for j, v in joints.items())

    if tolerance is not None:
        if not robot.wait_until(within, settle):
            now = robot.joint_positions()
            worst = max(joints, key=lambda j: abs(now[j] - float(joints[j])))
            raise BehaviourTimeoutError(
                f"joint '{worst}' at {now[worst]:.3f}, reference {float(joints[worst]):.3f} "
                f"after {settle:g} s",
                task=handle.name,
            )
    else:
        hold(robot, settle)
    now = robot.joint_positions()
    return {j: now[j] - before[j] for j in joints}


def change_base_link(robot: Robot, task: str | Any, base_link: str) -> None:
    """Express a Cartesian task in another link (the robot does not move)."""
    handle = _task(robot, task)
    try:
        handle.set_base_link(base_link)
    except CartesioError as exc:
        raise BehaviourError(exc.message, task=handle.name) from None
    if handle.get_base_link() != base_link:
        raise BehaviourError(f"base link is still '{handle.get_base_link()}'", task=handle.name)


def load_controller(
    robot: Robot, name: str, stack: str | Path | None = None, *, settle: float = 0.0
) -> None:
    """Swap to the controller implementation ``name`` (with its stack file, if given)."""
    try:
        loaded = robot.load_controller(name, Path(stack) if stack is not None else None)
    except CartesioError as exc:
        raise BehaviourError(f"cannot load controller '{name}': {exc.format()}") from None
    if loaded != name or robot.controller_name != name:
        raise BehaviourError(f"controller '{name}' did not load (running: {loaded})")
    if settle > 0:
        hold(robot, settle)


def wait_for(robot: Robot, condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Wait until ``condition()`` holds; fail with "timed out ... waiting for <what>"."""
    if not robot.wait_until(condition, timeout):
        raise BehaviourTimeoutError(f"timed out after {timeout:g} s waiting for {what}")


def hold(robot: Robot, seconds: float) -> None:
    """Let the robot run for ``seconds`` (control time offline, wall-clock time remotely)."""
    robot.wait_until(lambda: False, seconds)


def rotation_between(u: Any, v: Any) -> np.ndarray:
    """The smallest rotation taking direction ``u`` onto direction ``v``."""
    a = np.asarray(u, dtype=float) / np.linalg.norm(u)
    b = np.asarray(v, dtype=float) / np.linalg.norm(v)
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        other = np.eye(3)[int(np.argmin(np.abs(a)))]
        perpendicular = np.cross(a, other)
        return pin.exp3(math.pi * perpendicular / np.linalg.norm(perpendicular))
    return pin.exp3(axis / s * math.atan2(s, c))


def yawed(pose: pin.SE3, degrees: float) -> pin.SE3:
    """``pose`` turned by ``degrees`` about the vertical through its origin."""
    turn = pin.rpy.rpyToMatrix(0.0, 0.0, math.radians(degrees))
    return pin.SE3(turn @ pose.rotation, pose.translation)
