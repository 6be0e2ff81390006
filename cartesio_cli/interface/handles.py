"""Task handles: the per-task part of the :class:`CartesianInterface` API.

A handle owns the *reference generation* of its task: online pose targets through a
jerk-limited Ruckig filter, timed waypoints, velocity references with a time-to-live, the
control mode and the base link. Every tick :meth:`TaskHandle.update` writes the task's
reference and feed-forward velocity, which the controller then solves for.

Poses are ``pinocchio.SE3`` in the task's base link; twists are ``[v, ω]`` (6-D).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import CancelledError, Future
from dataclasses import replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.interface.planning import plan_waypoints, planning_delay, waypoint_times
from cartesio_cli.interface.trajectory import MotionLimits, OnlinePoseFilter, WaypointTrajectory
from cartesio_cli.stack.registry import Reference
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.references import (
    PROTOCOLS,
    BaseLinkMovable,
    PointReferenced,
    PoseReferenced,
    PostureReferenced,
)

if TYPE_CHECKING:
    from cartesio_cli.interface.base import CartesianInterface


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


def _finite(name: str, value: Any, shape: tuple[int, ...], task: str) -> np.ndarray:
    return rules.array(value, name, shape, task=task)


class TaskHandle:
    """What every task offers: activation, gain (lambda) and weight."""

    def __init__(self, ci: CartesianInterface, task: Task) -> None:
        self._ci = ci
        self.task = task
        self.name = task.name
        self.kind = task.spec.type  # the stack's type name
        self.reference_kind = task.spec.task_type.reference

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


class ReferenceHandle(TaskHandle):
    """Reference generation shared by pose-like tasks (Cartesian, Gaze, Com).

    Online targets pass a jerk-limited Ruckig filter, waypoints a C² trajectory; in velocity
    mode the twist command drives the filter's velocity interface and expires after
    :attr:`velocity_ttl`. Subclasses say how the task's reference reads and writes as a pose.
    """

    def __init__(self, ci: CartesianInterface, task: Task) -> None:
        super().__init__(ci, task)
        self.limits = MotionLimits()
        self.mode = ControlMode.POSITION if task.active else ControlMode.DISABLED
        self.velocity_ttl = DEFAULT_VELOCITY_TTL
        self._filter = OnlinePoseFilter(ci.dt, self.limits, self._read_reference())
        self._trajectory: WaypointTrajectory | None = None
        self._plan: Future[WaypointTrajectory] | None = None  # waypoints being planned
        self._plan_start = 0.0  # when their motion begins
        self._trajectory_delay = 0.0  # how late the current trajectory started (a late plan)
        self._twist_command = np.zeros(6)
        self._twist_frame: str | None = None
        self._twist_time = -math.inf
        self._applied_twist: np.ndarray | None = None
        self._target: pin.SE3 | None = None  # the last pose target given to the filter
        self._moving = False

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
        """Go to ``pose`` (in the base link) through the jerk-limited online filter."""
        pose = rules.se3(pose, task=self.name)
        self._require_mode(ControlMode.POSITION, "pose references")
        self._check_reach(pose, "the reference")
        if (
            self._trajectory is None
            and self._target is not None
            and np.array_equal(pose.homogeneous, self._target.homogeneous)
        ):
            return  # the same target again (a streaming client): nothing to re-plan
        self._cancel_plan()
        self._trajectory = None
        self._target = pose
        self._filter.set_target(pose)
        self._moving = True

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
        self._cancel_plan()
        if count == 1:
            self._trajectory_delay = 0.0
            self._trajectory = plan()
            self._target = None
            self._moving = True
            return None
        self._filter.reset(start)  # hold, at rest, while the plan is computed
        self._trajectory = None
        self._target = None
        self._twist_time = -math.inf
        self._plan_start = plan.args[2]
        self._plan = self._ci.planner.submit(plan)
        self._moving = True
        return self._plan

    def _cancel_plan(self) -> None:
        if self._plan is not None:
            self._plan.cancel()
            self._plan = None

    def _take_plan(self, time: float) -> bool:
        """At its start, the pending plan becomes the trajectory (True); False while waiting,
        and when the plan was refused (the task then holds).

        A plan not ready at its start is never waited for: the task holds until it is, and
        the motion starts that much later (a fault: the machine planned slower than
        :func:`planning_delay` assumes).
        """
        assert self._plan is not None
        if time + 1e-12 < self._plan_start or not self._plan.done():
            return False
        future, self._plan = self._plan, None
        try:
            self._trajectory = future.result()
        except (CancelledError, CartesioError):
            self._moving = False  # the command's future says why; the task holds
            return False
        self._trajectory_delay = (
            max(0.0, round((time - self._plan_start) / self._ci.dt)) * self._ci.dt
        )
        if self._trajectory_delay > 0:
            late = TimeoutError(
                f"waypoint plan late: the motion starts {self._trajectory_delay * 1e3:.0f} ms late"
            )
            self._ci.faults.record(f"task '{self.name}'", late)
        return True

    def set_velocity_reference(self, twist: Sequence[float], frame: str | None = None) -> None:
        """Move at ``twist`` ([v, ω], in ``frame`` axes; default the base link) for a while.

        Only in velocity mode. The command expires after :attr:`velocity_ttl` seconds (the
        reference then brakes to rest within the acceleration limits): a dead client stops.
        """
        command = _finite("twist", twist, (6,), self.name)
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
        self._twist_command = command
        self._twist_frame = frame
        self._twist_time = self._ci.time
        self._applied_twist = None
        self._target = None
        self._moving = True

    def abort(self) -> None:
        """Stop any motion: brake to rest within the acceleration and jerk limits, then hold."""
        self._cancel_plan()
        if self._trajectory is not None:
            pose, twist = self._trajectory.sample(self._ci.time)
            self._filter.reset(pose, twist)
            self._trajectory = None
        self._twist_time = -math.inf
        self._target = None
        self._filter.brake()
        self._moving = True

    def get_pose_reference(self) -> tuple[pin.SE3, np.ndarray]:
        """The current reference pose and twist (in the base link)."""
        return self._read_reference(), self._velocity_reference()

    def get_task_state(self) -> TaskState:
        """``reaching`` while a target, waypoints or a velocity command are under way."""
        return TaskState.REACHING if self._moving else TaskState.ONLINE

    def wait_reach(self, timeout: float) -> bool:
        """Block until the task is ``online`` (True) or ``timeout`` seconds pass (False)."""
        return self._ci.wait_until(lambda: not self._moving, timeout)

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
        self._cancel_plan()
        self._trajectory = None
        self._twist_time = -math.inf
        self._target = None
        self._filter.reset(self._read_reference())
        self._moving = False

    def update(self, time: float, dt: float) -> None:
        if self.mode == ControlMode.DISABLED or not self._moving:
            return
        if self._plan is not None and not self._take_plan(time):
            return  # holding until the waypoints' motion begins (the filter is at rest)
        if self._trajectory is not None:
            pose, twist = self._trajectory.sample(time - self._trajectory_delay)
            self._write_reference(pose, twist)
            if time - self._trajectory_delay >= self._trajectory.end_time:
                self._filter.reset(pose)
                self._trajectory = None
                self._moving = False
            return
        if self.mode == ControlMode.VELOCITY:
            alive = time - self._twist_time <= self.velocity_ttl + 1e-12
            target = self._twist_in_base() if alive else np.zeros(6)
            if self._applied_twist is None or not np.array_equal(target, self._applied_twist):
                self._filter.set_target_velocity(target)
                self._applied_twist = target
        pose = self._filter.step()
        self._write_reference(pose, self._filter.velocity())
        expired = time - self._twist_time > self.velocity_ttl
        if self._filter.is_settled() and (self.mode == ControlMode.POSITION or expired):
            self._moving = False
            self._write_reference(pose, np.zeros(6))

    def _twist_in_base(self) -> np.ndarray:
        """The twist command in base-link axes (it may be given in any frame)."""
        frame, base = self._twist_frame, self._base_link()
        if frame is None or frame == base:
            return self._twist_command
        robot = self._ci.robot
        rotation = robot.pose(robot.frame_id(frame), robot.frame_id(base)).rotation
        return np.r_[rotation @ self._twist_command[:3], rotation @ self._twist_command[3:]]


class CartesianHandle(ReferenceHandle):
    """A 6-D pose task (also Gaze: the reference's translation is the point looked at)."""

    ctask: PoseReferenced

    def __init__(self, ci: CartesianInterface, task: Any) -> None:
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

    def set_base_link(self, base_link: str) -> None:
        """Express the task in another base link, without moving the robot.

        The current reference is re-expressed in the new base; references sent after the
        switch are in the new base.
        """
        task = self.ctask
        if not isinstance(task, BaseLinkMovable):
            raise self._error(f"a {self.kind} task cannot change base link")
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
        self._cancel_plan()
        self._trajectory = None
        self._target = None
        self._twist_time = -math.inf
        self._filter.reset(self.ctask.reference)
        self.ctask.velocity_reference[:] = 0.0
        self._moving = False

    def properties(self) -> dict[str, Any]:
        props = super().properties()
        props["distal_link"] = self.ctask.distal_link
        return props


class PointHandle(ReferenceHandle):
    """A point in the world (the centre of mass...): a position reference, same filter and
    modes as a pose (its rotation is ignored)."""

    point_task: PointReferenced

    def __init__(self, ci: CartesianInterface, task: Any) -> None:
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

    def set_position_reference(self, position: Sequence[float]) -> None:
        """Move the point to ``position`` (world)."""
        self.set_pose_reference(pin.SE3(np.eye(3), _finite("position", position, (3,), self.name)))

    def get_position_reference(self) -> np.ndarray:
        """The current reference (world)."""
        return self.point_task.reference.copy()

    def get_current_position(self) -> np.ndarray:
        """The point now (world)."""
        return self.point_task.current_position()


class PosturalHandle(TaskHandle):
    """Joint-space posture: references by joint name."""

    ptask: PostureReferenced

    def __init__(self, ci: CartesianInterface, task: Any) -> None:
        super().__init__(ci, task)
        self.ptask = task
        self._layout: tuple[object, list[str], np.ndarray] | None = None

    def set_reference_posture(self, posture: dict[str, float]) -> None:
        """New reference positions for the named joints (others keep theirs)."""
        robot = self._ci.robot
        model = robot.model
        updates: list[tuple[int, float]] = []
        for joint, value in rules.mapping(posture, "posture", task=self.name).items():
            rules.name(joint, "a joint name", task=self.name)
            if joint not in robot.joint_names:
                raise self._error(
                    f"unknown joint '{joint}'",
                    suggestions=close_matches(str(joint), robot.joint_names),
                )
            value = rules.number(value, f"joint '{joint}' position", task=self.name)
            iv = robot.dof_index(joint)
            lo, hi = robot.q_lower[iv], robot.q_upper[iv]
            if not lo <= value <= hi:
                raise self._error(f"joint '{joint}': {value} is outside its limits [{lo}, {hi}]")
            updates.append((model.joints[model.getJointId(joint)].idx_q, float(value)))
        for index, value in updates:
            self.ptask.reference[index] = value

    def get_reference_posture(self) -> dict[str, float]:
        """The reference position of every joint."""
        return self._posture(self.ptask.reference)

    def get_current_posture(self) -> dict[str, float]:
        """The position of every joint now."""
        return self._posture(self._ci.robot.q)

    def _posture(self, q: np.ndarray) -> dict[str, float]:
        names, indices = self._posture_layout()
        return dict(zip(names, q[indices].tolist(), strict=True))

    def _posture_layout(self) -> tuple[list[str], np.ndarray]:
        """Names and configuration indices of the one-coordinate joints (cached: the snapshot
        asks for the posture every tick)."""
        robot = self._ci.robot
        cached = self._layout
        if cached is None or cached[0] is not robot:
            model = robot.model
            joints = [(n, model.joints[model.getJointId(n)]) for n in robot.joint_names]
            names = [n for n, j in joints if j.nq == 1]
            indices = np.array([j.idx_q for _, j in joints if j.nq == 1], dtype=int)
            cached = self._layout = (robot, names, indices)
        return cached[1], cached[2]


HANDLES: dict[Reference, Callable[[CartesianInterface, Any], TaskHandle]] = {
    Reference.POSE: CartesianHandle,
    Reference.GAZE: CartesianHandle,
    Reference.POINT: PointHandle,
    Reference.POSTURE: PosturalHandle,
    Reference.NONE: TaskHandle,
}


def make_handle(ci: CartesianInterface, task: Task) -> TaskHandle:
    """The handle for a task: the one its type's reference calls for (the task class must
    implement that reference's protocol, :mod:`cartesio_cli.tasks.references`)."""
    reference = task.spec.task_type.reference
    protocol = PROTOCOLS.get(reference)
    if protocol is not None and not isinstance(task, protocol):
        raise CartesioError(
            f"a {task.spec.type} task takes a {reference} reference but its class "
            f"{type(task).__name__} does not implement {protocol.__name__}",
            task=task.name,
        )
    return HANDLES[reference](ci, task)
