"""The ``<task>/reach`` action: timed waypoints, feedback while moving, errors at the end.

Goal: poses (in the task's base link) and their times (s from now), ``incremental`` to make
each pose relative to the reference at the start. The goal becomes one ``set_waypoints``
command; a monitor thread then follows the snapshots (feedback: current reference, current
pose, segment), forwards a cancel as ``abort``, and when the task is ``online`` again waits
for the task error to settle (1e-4, at most 1 s) before reporting the final pose's error
against the last waypoint (the reference once the trajectory ended).
The executor never blocks: the action callback awaits a future the monitor completes.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from cartesio_msgs.action import Reach
from rclpy.action import ActionServer, CancelResponse, GoalResponse

from cartesio_cli.interface.planning import planning_delay
from cartesio_cli.ros import names
from cartesio_cli.ros.bridge import LoopBridge
from cartesio_cli.ros.conversions import pose_args, pose_error, pose_msg
from cartesio_cli.ros.guard import describe
from cartesio_cli.runtime.snapshot import TaskSnapshot
from cartesio_cli.validation import MAX_ITEMS, safe_text

SETTLE_ERROR = 1e-4  # norm of the task error's selected rows (m and rad)
SETTLE_TIMEOUT = 1.0  # s of waiting for the tracking error after the last waypoint
POLL = 0.01  # s between looks at the snapshots


def _settled(task: TaskSnapshot) -> bool:
    return bool(np.linalg.norm(task.error) <= SETTLE_ERROR)


@dataclass
class _Outcome:
    status: str  # succeeded | aborted | canceled
    result: Any


class ReachServer:
    """The action server of one Cartesian task."""

    def __init__(self, node: Any, bridge: LoopBridge, task: str) -> None:
        self.node = node
        self.bridge = bridge
        self.task = task
        self._closed = threading.Event()
        self._threads: set[threading.Thread] = set()
        self.server = ActionServer(
            node,
            Reach,
            names.task_topic(task, names.REACH),
            self._execute,
            goal_callback=self._goal,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
        )

    def destroy(self) -> None:
        """End running goals' monitors and remove the action server from the node."""
        self._closed.set()
        for thread in list(self._threads):
            thread.join(1.0)
        self.server.destroy()

    # ------------------------------------------------------------------ callbacks
    def _goal(self, goal: Any) -> GoalResponse:
        # Malformed goals are accepted and then aborted with a message (a rejected goal
        # carries no text back to the client).
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle: Any) -> Any:
        executor = self.node.executor
        future = executor.create_future()
        future.add_done_callback(lambda _f: None)  # makes set_result wake the executor

        def monitor() -> None:
            try:
                outcome = self._monitor(goal_handle)
            except Exception as exc:  # a removed task, the node gone, a bug: end the goal
                message = safe_text(describe(exc))
                outcome = _Outcome("aborted", Reach.Result(success=False, message=message))
            finally:
                self._threads.discard(threading.current_thread())
            if not self._closed.is_set():
                future.set_result(outcome)

        thread = threading.Thread(target=monitor, name=f"reach-{self.task}", daemon=True)
        self._threads.add(thread)
        thread.start()
        outcome: _Outcome = await future
        if outcome.status == "succeeded":
            goal_handle.succeed()
        elif outcome.status == "canceled":
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return outcome.result

    # ------------------------------------------------------------------ monitor thread
    def _fail(self, message: str) -> _Outcome:
        self.bridge.report(message)
        return _Outcome("aborted", Reach.Result(success=False, message=message))

    def _monitor(self, goal_handle: Any) -> _Outcome:
        goal = goal_handle.request
        times = [float(t) for t in goal.time]
        if len(goal.frames) == 0 or len(goal.frames) != len(times):
            return self._fail(
                f"task '{self.task}': reach needs as many times as frames "
                f"(got {len(goal.frames)} frames, {len(times)} times)"
            )
        if len(times) > MAX_ITEMS:
            return self._fail(
                f"task '{self.task}': at most {MAX_ITEMS} waypoints per goal, got {len(times)}"
            )
        waypoints = [[t, pose_args(p)] for t, p in zip(times, goal.frames, strict=True)]
        command = self.bridge.command(
            "set_waypoints", self.task, waypoints=waypoints, incremental=bool(goal.incremental)
        )
        # Several waypoints are planned outside the tick: the motion starts after a delay.
        delay = planning_delay(len(times), self.bridge.runner.loop.dt) if len(times) > 1 else 0.0
        applied = self.bridge.call(command, timeout=2.0 + 2.0 * delay)
        if not applied.success:
            return self._fail(applied.message)
        start = self._wait_tick(applied.tick)
        if start is None:
            return self._fail(f"task '{self.task}': the control loop stopped")
        t0 = start.time + delay
        # Control time can lag the wall clock on a loaded machine: bound both.
        end_control = t0 + max(times) + 10.0
        end_wall = time.monotonic() + 10.0 * max(times) + 30.0
        settle_until: float | None = None
        while not self._closed.is_set():
            snapshot = self.bridge.latest
            task = self.bridge.task(self.task)
            if goal_handle.is_cancel_requested:
                self.bridge.call(self.bridge.command("abort", self.task))
                return _Outcome("canceled", self._result(task, False, "canceled"))
            if not goal_handle.is_active:
                return _Outcome("aborted", self._result(task, False, "preempted"))
            goal_handle.publish_feedback(self._feedback(task, snapshot.time - t0, times))
            if task.state == "online":
                now = time.monotonic()
                settle_until = settle_until or now + SETTLE_TIMEOUT
                if _settled(task) or now > settle_until:
                    return _Outcome("succeeded", self._result(task, True, ""))
            elif snapshot.time > end_control or time.monotonic() > end_wall:
                return self._fail(f"task '{self.task}': reach did not finish in time")
            time.sleep(POLL)
        return _Outcome("aborted", Reach.Result(success=False, message="the server stopped"))

    def _wait_tick(self, tick: int) -> Any:
        return self.bridge.runner.wait_for_tick(tick, 2.0)

    @staticmethod
    def _feedback(task: TaskSnapshot, elapsed: float, times: list[float]) -> Any:
        feedback = Reach.Feedback()
        if task.reference is not None and task.pose is not None:
            feedback.current_reference = pose_msg(task.reference)
            feedback.current_pose = pose_msg(task.pose)
        segment = next((i for i, t in enumerate(times) if elapsed < t), len(times) - 1)
        feedback.current_segment_id = int(segment)
        return feedback

    @staticmethod
    def _errors(task: TaskSnapshot) -> tuple[float, float]:
        if task.pose is None or task.reference is None:
            return math.inf, math.inf
        return pose_error(task.pose, task.reference)

    def _result(self, task: TaskSnapshot, success: bool, message: str) -> Any:
        result = Reach.Result(success=success, message=message)
        if task.pose is not None:
            result.final_frame = pose_msg(task.pose)
            result.position_error_norm, result.orientation_error_angle = self._errors(task)
        return result
