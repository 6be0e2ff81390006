"""Planning outside the control tick: waypoint trajectories are computed by a planner.

Checking a waypoint trajectory against the task's limits costs about a millisecond per
waypoint, far more than a control period. So a command with several waypoints does not plan
in the tick that applies it: the task holds where it is, a :class:`Planner` computes the
trajectory (in a worker thread when the loop runs in real time, at once offline), and the
motion begins after a delay that depends only on the number of waypoints
(:func:`planning_delay`). That keeps runs deterministic: a replay starts the same motion at
the same tick, however fast the machine plans. A plan not ready at its start (a machine far
slower than assumed) is never waited for: the motion starts when it is, and that is counted
as a fault.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Protocol, TypeVar

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.trajectory import MotionLimits, WaypointTrajectory

T = TypeVar("T")

#: Planning time assumed per waypoint and fixed (s): about five times what this machine needs
#: with the loop and ROS running beside the planner.
SECONDS_PER_WAYPOINT = 0.003
BASE_DELAY = 0.005
#: Samples per segment when checking a trajectory against the limits.
LIMIT_SAMPLES = 64


def planning_delay(waypoints: int, dt: float) -> float:
    """Seconds between a command with ``waypoints`` waypoints and the start of its motion
    (a whole number of control periods)."""
    ticks = math.ceil(round((BASE_DELAY + SECONDS_PER_WAYPOINT * waypoints) / dt, 9))
    return ticks * dt


class Planner(Protocol):
    """Runs planning jobs; returns their futures."""

    def submit(self, job: Callable[[], T]) -> Future[T]:
        """Start ``job`` (now, or in a worker)."""
        ...


class InlinePlanner:
    """Plans at once, in the caller's thread (offline runs, tests, replay)."""

    def submit(self, job: Callable[[], T]) -> Future[T]:
        future: Future[T] = Future()
        try:
            future.set_result(job())
        except Exception as exc:  # delivered through the future, as a worker would
            future.set_exception(exc)
        return future


class ThreadPlanner:
    """Plans in one daemon worker thread (a loop running in real time)."""

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()

    def submit(self, job: Callable[[], T]) -> Future[T]:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(1, thread_name_prefix="cartesio-planner")
            return self._pool.submit(job)

    def close(self) -> None:
        """Stop the worker (pending jobs are finished first)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def chain(source: Future[Any], target: Future[Any]) -> None:
    """Complete ``target`` with ``source``'s outcome once it is known (any thread)."""

    def copy(done: Future[Any]) -> None:
        if target.done():
            return
        error = done.exception()
        if error is not None:
            target.set_exception(error)
        else:
            target.set_result(None)

    source.add_done_callback(copy)


def waypoint_times(waypoints: Sequence[Any], task: str) -> list[float]:
    """The times of ``(time, pose)`` pairs: finite, > 0, strictly increasing (quick to check,
    so a caller learns at once that its list is malformed)."""
    times: list[float] = []
    for i, item in enumerate(waypoints):
        pair = rules.sequence(item, f"waypoint {i} (time, pose)", 2, 2, task=task)
        t = rules.number(
            pair[0], f"waypoint {i} time", 0.0, rules.MAX_WAYPOINT_TIME, low_open=True, task=task
        )
        if times and t <= times[-1]:
            raise CartesioError(
                f"waypoint {i} time {t:g} s is invalid: waypoint times must be strictly "
                f"increasing (waypoint {i - 1} is at {times[-1]:g} s)",
                task=task,
            )
        times.append(t)
    return times


def plan_waypoints(
    waypoints: Sequence[tuple[Any, Any]],
    start: pin.SE3,
    start_time: float,
    limits: MotionLimits,
    incremental: bool,
    current: pin.SE3,
    radius: float,
    task: str,
) -> WaypointTrajectory:
    """The checked trajectory from ``start`` (at rest at ``start_time``) through
    ``waypoints`` — ``(time, pose)`` pairs, poses as ``SE3`` or ``{position, quaternion}``.

    A pure function of its arguments (safe in a worker thread). Raises
    :class:`CartesioError` for a bad waypoint, one farther than ``radius`` from the task's
    ``current`` pose, or a timing beyond the ``limits``.
    """
    timed: list[tuple[float, pin.SE3]] = []
    for i, (t, (_, raw)) in enumerate(zip(waypoint_times(waypoints, task), waypoints, strict=True)):
        pose = (
            rules.se3_from_dict(raw, f"waypoint {i}", task=task)
            if isinstance(raw, Mapping)
            else rules.se3(raw, f"waypoint {i}", task=task)
        )
        if incremental:
            pose = pin.SE3(pose.rotation @ start.rotation, start.translation + pose.translation)
        distance = float(np.linalg.norm(pose.translation - current.translation))
        if distance > radius:
            raise CartesioError(
                f"waypoint {i} is {distance:.3g} m from where the task is: beyond the "
                f"{radius:.3g} m any reference of this robot may ask for (10 robot sizes)",
                task=task,
            )
        timed.append((t, pose))
    try:
        trajectory = WaypointTrajectory(timed, start, start_time, limits)
    except ValueError as exc:
        raise CartesioError(str(exc), task=task) from None
    violations = trajectory.check_limits(LIMIT_SAMPLES)
    if violations:
        raise CartesioError(
            "waypoints too fast for the task's limits: " + "; ".join(map(str, violations)),
            task=task,
        )
    return trajectory
