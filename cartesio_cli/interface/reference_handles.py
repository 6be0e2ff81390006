"""Handles of tasks whose reference moves in space: a link pose, a gaze target, a point.

Online targets pass a jerk-limited Ruckig filter, waypoints a C² trajectory, twists (velocity
mode) the filter's velocity interface with a time-to-live; what the reference is doing is one
:mod:`~cartesio_cli.interface.motion` value. Poses are ``pinocchio.SE3`` in the task's base
link; twists ``[v, ω]``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from concurrent.futures import CancelledError, Future
from dataclasses import replace
from typing import Any, cast

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.interface.clock import reached
from cartesio_cli.interface.motion import Filtering, Following, Holding, Motion, Planning, Streaming
from cartesio_cli.interface.planning import plan_waypoints, planning_delay, waypoint_times
from cartesio_cli.interface.task_handle import (
    CONTROL_MODES,
    DEFAULT_VELOCITY_TTL,
    LIMIT_RANGES,
    ControlMode,
    HandleHost,
    TaskHandle,
    TaskState,
)
from cartesio_cli.interface.trajectory import MotionLimits, OnlinePoseFilter, WaypointTrajectory
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.references import BaseLinkMovable, PointReferenced, PoseReferenced


class ReferenceHandle(TaskHandle):
    """Reference generation shared by pose-like tasks (Cartesian, Gaze, Com).

    Online targets pass a jerk-limited Ruckig filter, waypoints a C² trajectory; in velocity
    mode the twist command drives the filter's velocity interface and expires after
    :attr:`velocity_ttl`. Subclasses say how the task's reference reads and writes as a pose.
    """

    def __init__(self, ci: HandleHost, task: Task) -> None:
        super().__init__(ci, task)
        self.limits = MotionLimits()
        self.mode = ControlMode.POSITION if task.active else ControlMode.DISABLED
        self.velocity_ttl = DEFAULT_VELOCITY_TTL
        self._filter = OnlinePoseFilter(ci.dt, self.limits, self._read_reference())
        self.motion: Motion = Holding()

    def _hand_over(self) -> None:
        """A trajectory being followed gives the filter its reference now (pose and twist): the
        next motion starts from where the reference is, not from where the trajectory began."""
        motion = self.motion
        if isinstance(motion, Following):
            pose, twist = motion.trajectory.sample(self._ci.time - motion.delay)
            self._filter.reset(pose, twist)

    def _begin(self, motion: Motion) -> None:
        """How a command changes the motion: a pending plan is cancelled, ``motion`` replaces
        what the reference was doing (``Holding()`` stops it). The per-tick :meth:`update`
        moves on by itself when a motion ends (a plan taken, a trajectory or a move done)."""
        if isinstance(self.motion, Planning):
            self.motion.plan.cancel()
        self.motion = motion

    # ------------------------------------------------------------------ pose access
    def _read_reference(self) -> pin.SE3:
        raise NotImplementedError

    def _write_reference(self, pose: pin.SE3, twist: np.ndarray) -> None:
        raise NotImplementedError

    def _velocity_reference(self) -> np.ndarray:
        raise NotImplementedError

    def _base_link(self) -> str:
        return "world"

    def get_base_link(self) -> str:
        """The frame the task is expressed in."""
        return self._base_link()

    def get_current_pose(self) -> pin.SE3:
        """The task's pose now (in its base link)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ references
    def set_pose_reference(self, pose: pin.SE3) -> None:
        """Go to ``pose`` (in the base link) through the jerk-limited online filter.

        The target the reference moves to or came to rest at, sent again (a client streaming
        an unchanged pose), costs one comparison: it was checked when it came, and nothing is
        re-planned.
        """
        target = getattr(self.motion, "target", None)  # holding or filtering towards it
        if (
            target is not None
            and self.mode == ControlMode.POSITION
            and isinstance(pose, pin.SE3)
            and pose == target  # exact: every entry equal
        ):
            return
        pose = rules.se3(pose, task=self.name)
        self._require_mode(ControlMode.POSITION, "pose references")
        self._check_reach(pose, "the reference")
        self._hand_over()
        self._begin(Filtering(pose))
        self._filter.set_target(pose)

    def set_waypoints(
        self, waypoints: Sequence[tuple[float, pin.SE3]], incremental: bool = False
    ) -> Future[WaypointTrajectory] | None:
        """Pass through timed poses (times in seconds from the start of the motion).

        With ``incremental`` each pose is relative to the current reference: its translation
        is added and its rotation applied on the left (both in the base link). Velocity is
        continuous at intermediate waypoints; the task is ``reaching`` until the last one.
        Poses may be ``SE3`` or ``{position, quaternion}`` mappings.

        One waypoint is planned at once and starts now; raises if its timing would exceed
        the task's limits. More are planned outside the tick (:mod:`.planning`): the task
        holds, the motion starts :func:`planning_delay` later, and the returned future says
        whether the plan was accepted (a refused plan never moves the task).
        """
        self._require_mode(ControlMode.POSITION, "waypoints")
        count = len(rules.sequence(waypoints, "waypoints", 1, rules.MAX_ITEMS, task=self.name))
        waypoint_times(waypoints, self.name)  # malformed lists are refused at once
        self._hand_over()
        start = self._filter.pose()
        now = self._ci.time
        robot = self._ci.robot
        plan = functools.partial(
            plan_waypoints,
            list(waypoints),
            start,
            now if count == 1 else now + planning_delay(count, self._ci.dt),
            replace(self.limits),
            incremental,
            self.get_current_pose(),
            robot.reference_radius,
            self.name,
        )
        if count == 1:
            self._begin(Following(plan()))  # a refused plan raises here: nothing changes
            return None
        future = self._ci.planner.submit(plan)
        self._begin(Planning(future, plan.args[2]))
        self._filter.reset(start)  # hold, at rest, while the plan is computed
        return future

    def _take_plan(self, time: float, pending: Planning) -> bool:
        """At its start, the pending plan becomes the trajectory (True); False while waiting,
        and when the plan was refused (the task then holds).

        A plan not ready at its start is never waited for: the task holds until it is, and
        the motion starts that much later (a fault: the machine planned slower than
        :func:`planning_delay` assumes).
        """
        if not reached(time, pending.start) or not pending.plan.done():
            return False
        try:
            trajectory = pending.plan.result()
        except (CancelledError, CartesioError):
            self.motion = Holding()  # the command's future says why; the task holds
            return False
        delay = max(0.0, round((time - pending.start) / self._ci.dt)) * self._ci.dt
        if delay > 0:
            late = TimeoutError(f"waypoint plan late: the motion starts {delay * 1e3:.0f} ms late")
            self._ci.faults.record(f"task '{self.name}'", late)
        self.motion = Following(trajectory, delay)
        return True

    def set_velocity_reference(self, twist: Sequence[float], frame: str | None = None) -> None:
        """Move at ``twist`` ([v, ω], in ``frame`` axes; default the base link) for a while.

        Only in velocity mode. The command expires after :attr:`velocity_ttl` seconds (the
        reference then brakes to rest within the acceleration limits): a dead client stops.
        """
        command = rules.array(twist, "twist", (6,), task=self.name)
        if np.abs(command).max() > rules.MAX_TWIST:
            bound = f"|x| <= {rules.MAX_TWIST:g}"
            raise self._error(f"twist is out of range ({bound}): {rules.quote(command.tolist())}")
        self._require_mode(ControlMode.VELOCITY, "velocity references")
        if frame is not None:
            rules.name(frame, "frame", task=self.name)
        if frame is not None and not self._ci.robot.has_frame(frame):
            raise self._error(
                f"unknown frame '{frame}'",
                suggestions=close_matches(frame, self._ci.robot.frame_names),
            )
        self._begin(Streaming(command, frame, self._ci.time))

    def abort(self) -> None:
        """Stop any motion: brake to rest within the acceleration and jerk limits, then hold."""
        self._hand_over()
        self._begin(Filtering(None))
        self._filter.brake()

    def get_pose_reference(self) -> tuple[pin.SE3, np.ndarray]:
        """The current reference pose and twist (in the base link)."""
        return self._read_reference(), self._velocity_reference()

    def write_pose_row(self, out: np.ndarray) -> None:
        """Write the reference pose, the current pose (each as x, y, z, qx, qy, qz, qw, in
        the base link) and the reference twist into ``out[:20]``: a snapshot row's pose
        block, filled each tick by the control process."""
        reference, twist = self.get_pose_reference()
        out[:7] = pin.SE3ToXYZQUAT(reference)
        out[7:14] = pin.SE3ToXYZQUAT(self.get_current_pose())
        out[14:20] = twist

    def get_task_state(self) -> TaskState:
        """``reaching`` while a target, waypoints or a velocity command are under way."""
        return TaskState.ONLINE if isinstance(self.motion, Holding) else TaskState.REACHING

    def wait_reach(self, timeout: float) -> bool:
        """Block until the task is ``online`` (True) or ``timeout`` seconds pass (False)."""
        return self._ci.wait_until(lambda: isinstance(self.motion, Holding), timeout)

    # ------------------------------------------------------------------ settings
    def set_control_mode(self, mode: str | ControlMode) -> None:
        """``position``, ``velocity`` or ``disabled``; switching holds the current pose."""
        new = ControlMode(rules.choice(mode, "control mode", CONTROL_MODES, task=self.name))
        if new == self.mode:
            return
        if new == ControlMode.DISABLED:
            self.task.active = False
        else:
            if self.mode == ControlMode.DISABLED:
                self.task.active = True
            self.reset()
        self.mode = new

    def get_control_mode(self) -> ControlMode:
        """The current control mode."""
        return self.mode

    def set_active(self, active: bool) -> None:
        """Include the task in the problem or leave it out (same as mode ``disabled``)."""
        super().set_active(active)
        if active and self.mode == ControlMode.DISABLED:
            self.mode = ControlMode.POSITION
        elif not active:
            self.mode = ControlMode.DISABLED

    def set_velocity_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s) and angular (rad/s) reference velocity."""
        self._set_limits("velocity", linear, angular)

    def set_acceleration_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s²) and angular (rad/s²) reference acceleration."""
        self._set_limits("acceleration", linear, angular)

    def set_jerk_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s³) and angular (rad/s³) reference jerk."""
        self._set_limits("jerk", linear, angular)

    def get_limits(self) -> MotionLimits:
        """The reference limits in use."""
        return self._filter.limits

    def _set_limits(self, what: str, linear: float, angular: float) -> None:
        (lo_lin, hi_lin), (lo_ang, hi_ang) = LIMIT_RANGES[what]
        linear = rules.number(linear, f"linear {what} limit", lo_lin, hi_lin, task=self.name)
        angular = rules.number(angular, f"angular {what} limit", lo_ang, hi_ang, task=self.name)
        limits = self._filter.limits
        setattr(limits, f"max_linear_{what}", float(linear))
        setattr(limits, f"max_angular_{what}", float(angular))
        self._filter.set_limits(limits)
        self.limits = limits

    def properties(self) -> dict[str, Any]:
        props = super().properties()
        props.update(
            base_link=self._base_link(),
            control_mode=self.mode.value,
            state=self.get_task_state().value,
        )
        return props

    def _check_reach(self, pose: pin.SE3, what: str) -> None:
        """Refuse a target farther from the task's current pose than the robot could go."""
        radius = self._ci.robot.reference_radius
        distance = float(np.linalg.norm(pose.translation - self.get_current_pose().translation))
        if distance > radius:
            raise self._error(
                f"{what} is {distance:.3g} m from where the task is: beyond the "
                f"{radius:.3g} m any reference of this robot may ask for (10 robot sizes)"
            )

    def _require_mode(self, mode: ControlMode, what: str) -> None:
        if self.mode != mode:
            raise self._error(
                f"{what} need {mode.value} mode, the task is in {self.mode.value} mode "
                f"(call set_control_mode('{mode.value}') first)"
            )

    # ------------------------------------------------------------------ per tick
    def reset(self) -> None:
        """Hold: the reference becomes the current pose, at rest."""
        self.task.reset_reference()
        self._begin(Holding())
        self._filter.reset(self._read_reference())

    def update(self, time: float, dt: float) -> None:
        motion = self.motion
        if self.mode == ControlMode.DISABLED or isinstance(motion, Holding):
            return
        if isinstance(motion, Planning):
            if not self._take_plan(time, motion):
                return  # holding until the waypoints' motion begins (the filter is at rest)
            motion = self.motion
        if isinstance(motion, Following):
            local = time - motion.delay
            pose, twist = motion.trajectory.sample(local)
            self._write_reference(pose, twist)
            if local >= motion.trajectory.end_time:
                self._filter.reset(pose)
                self.motion = Holding()
            return
        streaming = motion if isinstance(motion, Streaming) else None
        if self.mode == ControlMode.VELOCITY:  # the filter ignores an unchanged twist
            alive = streaming is not None and reached(streaming.since + self.velocity_ttl, time)
            twist = self._twist_in_base(streaming) if alive and streaming else np.zeros(6)
            self._filter.set_target_velocity(twist)
        pose = self._filter.step()
        self._write_reference(pose, self._filter.velocity())
        expired = streaming is None or time - streaming.since > self.velocity_ttl
        if self._filter.is_settled() and (self.mode == ControlMode.POSITION or expired):
            self.motion = Holding(motion.target if isinstance(motion, Filtering) else None)
            self._write_reference(pose, np.zeros(6))

    def _twist_in_base(self, streaming: Streaming) -> np.ndarray:
        """The twist command in base-link axes (it may be given in any frame)."""
        frame, base = streaming.frame, self._base_link()
        if frame is None or frame == base:
            return streaming.twist
        robot = self._ci.robot
        rotation = robot.pose(robot.frame_id(frame), robot.frame_id(base)).rotation
        return np.r_[rotation @ streaming.twist[:3], rotation @ streaming.twist[3:]]


class LinkPoseHandle(ReferenceHandle):
    """A link's pose in a base link (Gaze: the reference's translation is the point looked
    at)."""

    ctask: PoseReferenced

    def __init__(self, ci: HandleHost, task: Any) -> None:
        self.ctask = task
        super().__init__(ci, task)

    def _read_reference(self) -> pin.SE3:
        return self.ctask.reference.copy()

    def _write_reference(self, pose: pin.SE3, twist: np.ndarray) -> None:
        self.ctask.reference = pose
        self.ctask.velocity_reference[:] = twist

    def _velocity_reference(self) -> np.ndarray:
        return self.ctask.velocity_reference.copy()

    def _base_link(self) -> str:
        return self.ctask.base_link

    def get_current_pose(self) -> pin.SE3:
        return self.ctask.current_pose()

    def get_distal_link(self) -> str:
        """The link the task moves."""
        return self.ctask.distal_link

    def write_pose_row(self, out: np.ndarray) -> None:
        task = self.ctask  # read in place: no copies of the reference and twist
        out[:7] = pin.SE3ToXYZQUAT(task.reference)
        out[7:14] = pin.SE3ToXYZQUAT(task.current_pose())
        out[14:20] = task.velocity_reference

    def properties(self) -> dict[str, Any]:
        props = super().properties()
        props["distal_link"] = self.ctask.distal_link
        return props


class CartesianHandle(LinkPoseHandle):
    """A 6-D pose task whose base link can change at run time."""

    def set_base_link(self, base_link: str) -> None:
        """Express the task in another base link, without moving the robot.

        The current reference is re-expressed in the new base; references sent after the
        switch are in the new base.
        """
        task = cast(BaseLinkMovable, self.ctask)  # make_handle checked it for pose types
        rules.name(base_link, "base link", task=self.name)
        if not self._ci.robot.has_frame(base_link):
            raise self._error(
                f"unknown base link '{base_link}'",
                suggestions=close_matches(str(base_link), self._ci.robot.frame_names),
            )
        if base_link == self.ctask.base_link:
            return
        if base_link == self.ctask.distal_link:
            raise self._error("the base link cannot be the distal link itself")
        task.set_base(base_link)
        self._begin(Holding())
        self._filter.reset(self.ctask.reference)
        self.ctask.velocity_reference[:] = 0.0


# A point's pose block (reference, current pose, twist) before its positions are written:
# identity quaternions (x, y, z, w) and no angular velocity.
_POINT_ROW = np.array([0.0] * 6 + [1.0] + [0.0] * 6 + [1.0] + [0.0] * 6)


class PointHandle(ReferenceHandle):
    """A point in the world (the centre of mass...): a position reference, same filter and
    modes as a pose (its rotation is ignored)."""

    point_task: PointReferenced

    def __init__(self, ci: HandleHost, task: Any) -> None:
        self.point_task = task
        super().__init__(ci, task)

    def _read_reference(self) -> pin.SE3:
        return pin.SE3(np.eye(3), self.point_task.reference.copy())

    def _write_reference(self, pose: pin.SE3, twist: np.ndarray) -> None:
        self.point_task.reference = pose.translation.copy()
        self.point_task.velocity_reference[:] = twist[:3]

    def _velocity_reference(self) -> np.ndarray:
        return np.r_[self.point_task.velocity_reference, np.zeros(3)]

    def get_current_pose(self) -> pin.SE3:
        return pin.SE3(np.eye(3), self.get_current_position())

    def write_pose_row(self, out: np.ndarray) -> None:
        task = self.point_task  # the poses' rotations are the identity, the twist linear
        out[:20] = _POINT_ROW
        out[:3] = task.reference
        out[7:10] = task.current_position()
        out[14:17] = task.velocity_reference

    def set_position_reference(self, position: Sequence[float]) -> None:
        """Move the point to ``position`` (world)."""
        point = rules.array(position, "position", (3,), task=self.name)
        self.set_pose_reference(pin.SE3(np.eye(3), point))

    def get_position_reference(self) -> np.ndarray:
        """The current reference (world)."""
        return self.point_task.reference.copy()

    def get_current_position(self) -> np.ndarray:
        """The point now (world)."""
        return self.point_task.current_position()
