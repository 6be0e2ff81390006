"""Reference generation for Cartesian tasks: an online jerk-limited filter and timed waypoints.

Conventions shared by everything in this module:

* poses are ``pinocchio.SE3`` expressed in the world (base) frame, times are in seconds;
* a *twist* is a 6-vector ``[v, w]``: ``v`` is the time derivative of the pose translation and
  ``w`` the angular velocity, both expressed in the world frame (Pinocchio's
  ``LOCAL_WORLD_ALIGNED`` convention); accelerations are the time derivatives of that twist.

Orientation is never interpolated with Euler angles.  Rotations are parameterised by a
rotation vector relative to an anchor rotation (``R = exp3(r) R0`` in the filter,
``R = R_i exp3(phi)`` on the waypoint segment that starts at waypoint ``i``).  The anchor is
the orientation the motion starts from, so the goal's rotation vector is a ``log3``, of norm
<= pi: every rotation takes the short way, far from the singularity of the parameterisation
(``|r| = 2 pi``), and there is no gimbal lock.  The SO(3) Jacobians convert between
rotation-vector rates and angular velocity/acceleration, which keeps both continuous when the
filter re-anchors and at the waypoints.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from numbers import Real

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import ruckig

__all__ = ["LimitViolation", "MotionLimits", "OnlinePoseFilter", "WaypointTrajectory"]

Vector = npt.NDArray[np.float64]

_DOFS = 6
_ZERO6 = [0.0] * _DOFS
_MAX_ANGULAR_DRIFT = 0.002  # re-anchor when rotation-vector and angular rates differ this much
_SETTLED_DRIFT = 1e-9  # the same once the goal is reached
_RATE_STEP = 1e-5  # rotation-vector step [rad] of the Jacobian-rate central difference
_LIMIT_TOLERANCE = 1e-9  # relative slack of check_limits (rounding, not a margin)


@dataclass
class MotionLimits:
    """Per-axis kinematic limits of a Cartesian reference.

    Every value bounds each world-frame component (not the Euclidean norm) of the reference,
    so a diagonal motion may reach ``sqrt(3)`` times the limit in norm.  Linear values are in
    m/s, m/s^2 and m/s^3 and are exact.  Angular values (rad/s, rad/s^2, rad/s^3) bound the
    rates of the rotation vector that :class:`OnlinePoseFilter` moves; these equal the world
    angular velocity, acceleration and jerk for rotations about a fixed axis (a move from rest
    that Ruckig phase-synchronises, which it always can when the linear limits are
    proportional to the angular ones, as the defaults are).  On curved rotations (a new
    target while rotating) the filter keeps them close, and the angular velocity and
    acceleration components stay within about 2 % of the limits, the angular jerk within
    about 10 % (the curvature term ``w x dw/dt`` is not a rotation-vector rate).
    """

    max_linear_velocity: float = 1.0
    max_linear_acceleration: float = 10.0
    max_linear_jerk: float = 100.0
    max_angular_velocity: float = 1.0
    max_angular_acceleration: float = 10.0
    max_angular_jerk: float = 100.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field that is not a finite positive number."""
        for field in fields(self):
            value = getattr(self, field.name)
            number = float(value) if isinstance(value, Real) and not isinstance(value, bool) else 0
            if not (math.isfinite(number) and number > 0):
                raise ValueError(
                    f"MotionLimits.{field.name} must be a finite positive number, got {value!r}"
                )


@dataclass(frozen=True)
class LimitViolation:
    """A peak of a :class:`WaypointTrajectory` above one of its :class:`MotionLimits`."""

    limit_name: str
    """Name of the exceeded ``MotionLimits`` field, e.g. ``"max_linear_velocity"``."""
    peak: float
    """Largest absolute world-frame component found."""
    limit: float
    """The limit value."""
    time: float
    """Absolute time of the peak [s]."""

    def __str__(self) -> str:
        return (
            f"{self.limit_name} exceeded: peak {self.peak:.4g} > limit {self.limit:.4g}"
            f" at t = {self.time:.3f} s"
        )


def _left_jacobian(phi: Vector) -> Vector:
    """SO(3) left Jacobian: ``d/dt exp3(phi) = [J_l(phi) phi_dot]_x exp3(phi)``."""
    return np.asarray(pin.Jexp3(-phi))


def _left_jacobians(phi: Vector) -> Vector:
    """:func:`_left_jacobian` of every row of ``phi`` (n × 3 → n × 3 × 3)."""
    theta2 = np.einsum("ni,ni->n", phi, phi)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    # J_l = I + (1 − cos θ)/θ² [φ]x + (θ − sin θ)/θ³ [φ]x², with Taylor terms near 0
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / safe**3)
    skew = np.zeros((phi.shape[0], 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = phi[:, 2], -phi[:, 1], phi[:, 0]
    return np.eye(3) + a[:, None, None] * skew + b[:, None, None] * (skew @ skew)


def _right_jacobian(phi: Vector) -> Vector:
    """SO(3) right Jacobian: ``d/dt exp3(phi) = exp3(phi) [J_r(phi) phi_dot]_x``."""
    return np.asarray(pin.Jexp3(phi))


def _jacobian_rate(jacobian: Callable[[Vector], Vector], phi: Vector, phi_dot: Vector) -> Vector:
    """``(d/dt jacobian(phi(t))) @ phi_dot``, by a central difference along ``phi_dot``."""
    speed = float(np.linalg.norm(phi_dot))
    if speed < 1e-12:
        return np.zeros(3)
    h = _RATE_STEP / speed
    return np.asarray(
        (jacobian(phi + h * phi_dot) - jacobian(phi - h * phi_dot)) @ phi_dot / (2.0 * h)
    )


def _per_dof(linear: float, angular: float) -> list[float]:
    """A Ruckig limit vector: ``linear`` for the 3 position DoFs, ``angular`` for the others."""
    return [float(linear)] * 3 + [float(angular)] * 3


def _orthonormalized(rotation: Vector) -> Vector:
    """The rotation matrix nearest ``rotation`` (removes accumulated rounding)."""
    return np.asarray(pin.Quaternion(rotation).normalized().matrix())


class OnlinePoseFilter:
    """Jerk-limited, time-optimal online filter of a pose reference, built on Ruckig.

    Ruckig moves six coordinates: the world position and the rotation vector ``r`` of the
    reference orientation ``R = exp3(r) R0`` about an anchor rotation ``R0``.  Whenever a
    target is set (or :meth:`brake` is called) the anchor becomes the current reference
    orientation, the current angular velocity and acceleration become the rotation-vector
    rates (exact at ``r = 0``) and the target becomes ``log3(R_target R0^T)``, whose norm is
    <= pi: the short way.  Retargeting while moving keeps velocity and acceleration continuous.

    For a rotation about a fixed axis (a move from rest that Ruckig phase-synchronises, see
    :class:`MotionLimits`) ``r`` stays on that axis and its rates *are* the angular
    velocity and acceleration.  On curved rotations they drift apart as ``|r|`` grows, so the
    filter re-anchors (and Ruckig replans from the same state) whenever they differ by more
    than 0.2 % of the limits.  See :class:`MotionLimits` for what the limits bound.  Should
    Ruckig's synchronisation fail numerically (rare, on some states reached while moving), the
    move continues with each DoF planned on its own.

    Typical use, once per control period::

        filt = OnlinePoseFilter(0.001, MotionLimits(), robot_pose)
        filt.set_target(goal)          # any time, also while moving
        reference = filt.step()        # then feed reference and filt.velocity() to the task
    """

    def __init__(self, dt: float, limits: MotionLimits, initial: pin.SE3) -> None:
        """Create a filter at rest at ``initial``, advancing ``dt`` seconds per :meth:`step`."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite positive number, got {dt!r}")
        self._dt = float(dt)
        self._otg = ruckig.Ruckig(_DOFS, self._dt)
        self._input = ruckig.InputParameter(_DOFS)
        self._output = ruckig.OutputParameter(_DOFS)
        self._limits = MotionLimits()
        self._anchor: Vector = np.eye(3)
        self._reference = pin.SE3.Identity()
        self._twist: Vector = np.zeros(_DOFS)
        self._acceleration: Vector = np.zeros(_DOFS)
        self._target: pin.SE3 | None = None
        self._settled = True
        self.set_limits(limits)
        self.reset(initial)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def limits(self) -> MotionLimits:
        """A copy of the limits in use (change them with :meth:`set_limits`)."""
        return replace(self._limits)

    def set_limits(self, limits: MotionLimits) -> None:
        """Use new limits from the next :meth:`step` on (the current motion is replanned)."""
        limits.validate()
        self._limits = replace(limits)
        self._input.max_velocity = _per_dof(limits.max_linear_velocity, limits.max_angular_velocity)
        self._input.max_acceleration = _per_dof(
            limits.max_linear_acceleration, limits.max_angular_acceleration
        )
        self._input.max_jerk = _per_dof(limits.max_linear_jerk, limits.max_angular_jerk)

    def reset(self, pose: pin.SE3, twist: Vector | None = None) -> None:
        """Jump to ``pose`` and hold it: at rest, or moving with ``twist`` and zero acceleration.

        A non-zero ``twist`` (world frame) lets a caller hand a moving reference over, e.g.
        before :meth:`brake`; unless told otherwise the filter then returns to ``pose``.
        """
        self._anchor = _orthonormalized(pose.rotation)
        self._reference = pin.SE3(self._anchor, np.array(pose.translation, dtype=float))
        self._twist = np.zeros(_DOFS) if twist is None else np.array(twist, float).reshape(_DOFS)
        self._acceleration = np.zeros(_DOFS)
        self._target = pin.SE3(self._reference)
        self._input.current_position = [*self._reference.translation, 0.0, 0.0, 0.0]
        self._start_move(ruckig.ControlInterface.Position, _ZERO6)
        self._otg.reset()
        self._settled = not self._twist.any()

    def set_target(self, pose: pin.SE3) -> None:
        """Move to ``pose`` (reached at rest), continuing smoothly from the current motion."""
        self._target = pin.SE3(pose)
        self._start_move(ruckig.ControlInterface.Position, _ZERO6)

    def set_target_velocity(self, twist: Vector) -> None:
        """Reach the world-frame twist ``[v, w]`` within the acceleration and jerk limits.

        Uses Ruckig's velocity interface; each component is clipped to its velocity limit.
        The reference then keeps that twist until the next target; calling this again with
        the same twist (e.g. every period) does not replan.
        """
        limits = np.array(self._input.max_velocity)
        target = np.clip(np.asarray(twist, dtype=float).reshape(_DOFS), -limits, limits)
        velocity_control = self._input.control_interface == ruckig.ControlInterface.Velocity
        if velocity_control and np.array_equal(target, self._input.target_velocity):
            return
        self._target = None
        self._start_move(ruckig.ControlInterface.Velocity, target.tolist())

    def brake(self) -> None:
        """Decelerate to rest as fast as the acceleration and jerk limits allow, then hold.

        Same as ``set_target_velocity(zeros)``; :meth:`set_target` starts moving again.
        """
        self.set_target_velocity(np.zeros(_DOFS))

    def step(self) -> pin.SE3:
        """Advance one control period and return the new reference pose."""
        self._settled = self._update() == ruckig.Result.Finished
        self._output.pass_to_input(self._input)
        self._read_state()
        # Once a goal is reached, re-anchor for any drift: a constant commanded twist is then
        # tracked exactly (the rotation vector grows along a fixed axis).
        if self._angular_drift() > (_SETTLED_DRIFT if self._settled else _MAX_ANGULAR_DRIFT):
            self._reanchor()
        return self.pose()

    def pose(self) -> pin.SE3:
        """A copy of the current reference pose."""
        return pin.SE3(self._reference)

    def velocity(self) -> Vector:
        """Twist ``[v, w]`` of the reference (world frame, see the module docstring)."""
        return self._twist.copy()

    def acceleration(self) -> Vector:
        """Time derivative of :meth:`velocity`."""
        return self._acceleration.copy()

    def is_settled(self) -> bool:
        """True once the reference has reached its goal.

        That is: at rest at the target pose, at the twist of :meth:`set_target_velocity`, or
        at rest after :meth:`brake`.  Updated by :meth:`step`, false right after a new goal.
        """
        return self._settled

    def _start_move(self, interface: ruckig.ControlInterface, velocity: list[float]) -> None:
        """Plan a new move from now: to the target pose or (velocity interface) ``velocity``."""
        self._input.control_interface = interface
        self._input.synchronization = ruckig.Synchronization.Phase
        self._input.target_velocity = velocity
        self._input.target_acceleration = _ZERO6
        self._reanchor()
        self._settled = False

    def _update(self) -> ruckig.Result:
        """One Ruckig update; falls back to unsynchronised DoFs if synchronisation fails.

        Ruckig's time synchronisation very rarely fails numerically on states reached while
        moving; each DoF is then planned alone (still limited and smooth) until the next move.
        """
        try:
            result = self._otg.update(self._input, self._output)
        except ruckig.RuckigError:
            if self._input.synchronization == ruckig.Synchronization.No:
                raise
            self._input.synchronization = ruckig.Synchronization.No
            result = self._otg.update(self._input, self._output)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"Ruckig could not compute the pose trajectory: {result}")
        return result

    def _read_state(self) -> None:
        """Reference pose, twist and acceleration from the Ruckig state."""
        position = np.array(self._input.current_position)
        velocity = np.array(self._input.current_velocity)
        acceleration = np.array(self._input.current_acceleration)
        r, r_dot = position[3:], velocity[3:]
        jacobian = _left_jacobian(r)
        self._reference.translation = position[:3]
        self._reference.rotation = pin.exp3(r) @ self._anchor
        velocity[3:] = jacobian @ r_dot
        acceleration[3:] = jacobian @ acceleration[3:] + _jacobian_rate(_left_jacobian, r, r_dot)
        self._twist, self._acceleration = velocity, acceleration

    def _angular_drift(self) -> float:
        """Largest gap between angular and rotation-vector rates, relative to the limits.

        Infinite once ``|r| > pi``, so that long rotations under velocity control re-anchor too.
        """
        if np.linalg.norm(self._input.current_position[3:]) > math.pi:
            return math.inf
        velocity_gap = np.abs(self._twist[3:] - self._input.current_velocity[3:]).max()
        acceleration_gap = np.abs(
            self._acceleration[3:] - self._input.current_acceleration[3:]
        ).max()
        return float(
            max(
                velocity_gap / self._limits.max_angular_velocity,
                acceleration_gap / self._limits.max_angular_acceleration,
            )
        )

    def _reanchor(self) -> None:
        """Make the current reference orientation the anchor (``r = 0``) without moving.

        At ``r = 0`` the left Jacobian is the identity and its rate term vanishes, so the
        world angular velocity and acceleration become the rotation-vector rates.
        """
        self._anchor = _orthonormalized(self._reference.rotation)
        state = self._input
        state.current_position = [*state.current_position[:3], 0.0, 0.0, 0.0]
        state.current_velocity = self._twist.tolist()
        state.current_acceleration = self._acceleration.tolist()
        if self._target is not None:
            rotation_vector = pin.log3(self._target.rotation @ self._anchor.T)
            state.target_position = [*self._target.translation, *rotation_vector]


@dataclass(frozen=True)
class _Segment:
    """Quintic from one knot to the next: columns are position then local rotation vector."""

    start_time: float
    duration: float
    rotation: Vector  # orientation of the segment's first knot
    coefficients: Vector  # (6 powers, 6 coordinates)


_POWERS = np.arange(6.0)
_FIRST = np.arange(1.0, 6.0)  # d/dt of tau^k is k tau^(k-1)
_SECOND = np.arange(2.0, 6.0) * np.arange(1.0, 5.0)


def _quintic(
    start: tuple[Vector, Vector, Vector], end: tuple[Vector, Vector, Vector], h: float
) -> Vector:
    """Coefficients of the quintic matching (value, rate, acceleration) at 0 and ``h``."""
    p0, v0, a0 = start
    p1, v1, a1 = end
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h**2) / (2 * h**3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h**2) / (2 * h**4)
    c5 = (12 * dp - 6 * (v1 + v0) * h - (a0 - a1) * h**2) / (2 * h**5)
    return np.array([p0, v0, a0 / 2, c3, c4, c5])


def _relative_times(waypoints: Sequence[tuple[float, pin.SE3]]) -> Vector:
    """Waypoint times, checked to be finite, positive and strictly increasing."""
    if not waypoints:
        raise ValueError("a WaypointTrajectory needs at least one waypoint")
    previous = 0.0
    for index, (time, pose) in enumerate(waypoints):
        if not isinstance(pose, pin.SE3):
            raise TypeError(f"waypoint {index}: pose must be a pinocchio.SE3, got {pose!r}")
        if not (math.isfinite(time) and time > previous):
            previous_one = f" (waypoint {index - 1} is at {previous!r})" if index else ""
            raise ValueError(
                f"waypoint {index}: time {time!r} is invalid: waypoint times, relative to "
                f"start_time, must be finite, > 0 and strictly increasing{previous_one}"
            )
        previous = time
    return np.array([time for time, _ in waypoints], dtype=float)


def _knot_rates(
    segment_rates: Vector, durations: Vector, stop_at_waypoints: bool
) -> tuple[Vector, Vector]:
    """Velocity and acceleration at every knot (zero at both ends), per world component.

    At an intermediate knot they are those of the parabola through the knot and its two
    neighbours, except that a component whose direction reverses (or that holds still on
    either side) is brought to rest there, which avoids overshoot.
    """
    velocities = np.zeros((len(durations) + 1, _DOFS))
    accelerations = np.zeros_like(velocities)
    if stop_at_waypoints or len(durations) < 2:
        return velocities, accelerations
    before, after = segment_rates[:-1], segment_rates[1:]
    h0, h1 = durations[:-1, None], durations[1:, None]
    moving_on = before * after > 0
    velocities[1:-1] = np.where(moving_on, (h1 * before + h0 * after) / (h0 + h1), 0.0)
    accelerations[1:-1] = np.where(moving_on, 2 * (after - before) / (h0 + h1), 0.0)
    return velocities, accelerations


_LIMIT_NAMES = (
    "max_linear_velocity",
    "max_angular_velocity",
    "max_linear_acceleration",
    "max_angular_acceleration",
)


class WaypointTrajectory:
    """A C2-smooth pose trajectory through timed waypoints, from rest to rest.

    Every waypoint is passed exactly at its time.  Positions follow one quintic per segment.
    The orientation on the segment from waypoint ``i`` to ``i + 1`` is ``R_i exp3(phi(t))``
    where ``phi`` is a quintic from 0 to ``log3(R_i^T R_{i+1})`` (norm <= pi, the short way);
    its end conditions are mapped through the SO(3) right Jacobian so that angular velocity
    and acceleration are continuous at the waypoints.  The velocity at an intermediate
    waypoint is a time-weighted average of the adjacent segments' mean velocities (per world
    component, zero where that component reverses); ``stop_at_waypoints`` stops at each one.

    Waypoint times are relative to ``start_time``; :meth:`sample` takes absolute times.
    Limits are only checked, never enforced: see :meth:`check_limits`.
    """

    def __init__(
        self,
        waypoints: Sequence[tuple[float, pin.SE3]],
        start: pin.SE3,
        start_time: float,
        limits: MotionLimits | None = None,
        stop_at_waypoints: bool = False,
        lazy: bool = False,
    ) -> None:
        """Plan from ``start`` at rest at ``start_time`` through ``waypoints``.

        ``waypoints`` holds ``(time, pose)`` pairs with times relative to ``start_time``,
        strictly increasing and > 0; a ``ValueError`` names the first offending index.
        With ``lazy`` the segments are built when first needed (or by :meth:`build_next`), so
        that a long list costs the control loop one segment per tick (see
        :class:`WaypointPlanning`); the trajectory is the same either way.
        """
        times = _relative_times(waypoints)
        if not math.isfinite(start_time):
            raise ValueError(f"start_time must be finite, got {start_time!r}")
        if limits is not None:
            limits.validate()
        self._limits = None if limits is None else replace(limits)
        self._poses = [pin.SE3(start), *(pin.SE3(pose) for _, pose in waypoints)]
        self._knot_times = (float(start_time) + np.concatenate(([0.0], times))).tolist()
        durations = np.diff(np.concatenate(([0.0], times)))
        rates = np.array(
            [
                np.concatenate((b.translation - a.translation, pin.log3(b.rotation @ a.rotation.T)))
                / h
                for a, b, h in zip(self._poses[:-1], self._poses[1:], durations, strict=True)
            ]
        )
        self._velocities, self._accelerations = _knot_rates(rates, durations, stop_at_waypoints)
        self._durations = durations
        self._segments: list[_Segment | None] = [None] * len(durations)
        self.built = 0  # segments built so far, in order
        if not lazy:
            while self.build_next() is not None:
                pass

    def build_next(self) -> _Segment | None:
        """Build the next segment not built yet (None when all are)."""
        if self.built == len(self._segments):
            return None
        index = self.built
        segment = self._segment(
            index, float(self._durations[index]), self._velocities, self._accelerations
        )
        self._segments[index] = segment
        self.built += 1
        return segment

    def _get_segment(self, index: int) -> _Segment:
        while self.built <= index:  # a lazy trajectory sampled ahead of its planning
            self.build_next()
        segment = self._segments[index]
        assert segment is not None
        return segment

    def _segment(
        self, index: int, duration: float, velocities: Vector, accelerations: Vector
    ) -> _Segment:
        """Quintic of segment ``index`` from world-frame knot velocities and accelerations."""
        first, last = self._poses[index], self._poses[index + 1]
        phi_end = pin.log3(first.rotation.T @ last.rotation)
        # Start: phi = 0, where phi_dot and phi_ddot are the body angular velocity/acceleration.
        start_rates = first.rotation.T @ velocities[index, 3:]
        start_accelerations = first.rotation.T @ accelerations[index, 3:]
        # End: body angular velocity w = J_r(phi) phi_dot, acceleration J_r phi_ddot + J_r' phi_dot.
        jacobian = _right_jacobian(phi_end)
        end_rates = np.linalg.solve(jacobian, last.rotation.T @ velocities[index + 1, 3:])
        end_accelerations = np.linalg.solve(
            jacobian,
            last.rotation.T @ accelerations[index + 1, 3:]
            - _jacobian_rate(_right_jacobian, phi_end, end_rates),
        )
        start = (
            np.concatenate((first.translation, np.zeros(3))),
            np.concatenate((velocities[index, :3], start_rates)),
            np.concatenate((accelerations[index, :3], start_accelerations)),
        )
        end = (
            np.concatenate((last.translation, phi_end)),
            np.concatenate((velocities[index + 1, :3], end_rates)),
            np.concatenate((accelerations[index + 1, :3], end_accelerations)),
        )
        coefficients = _quintic(start, end, duration)
        return _Segment(self._knot_times[index], duration, first.rotation.copy(), coefficients)

    @property
    def start_time(self) -> float:
        """Absolute time of the start pose [s]."""
        return float(self._knot_times[0])

    @property
    def end_time(self) -> float:
        """Absolute time of the last waypoint [s]."""
        return float(self._knot_times[-1])

    @property
    def waypoint_times(self) -> list[float]:
        """Absolute times of the waypoints [s]."""
        return list(self._knot_times[1:])

    def segment_index(self, t: float) -> int:
        """Index of the segment active at absolute time ``t``.

        Segment ``i`` ends at waypoint ``i``; the index is clamped to the first (last) segment
        before the start (after the end).
        """
        index = bisect_right(self._knot_times, t) - 1
        return min(max(index, 0), len(self._segments) - 1)

    def sample(self, t: float) -> tuple[pin.SE3, Vector]:
        """Pose and world-frame twist ``[v, w]`` at absolute time ``t``.

        Before the start this is the start pose, after the end the last waypoint, both at rest.
        """
        pose, twist, _ = self._evaluate(t, with_acceleration=False)
        return pose, twist

    def check_limits(self, samples_per_segment: int = 200) -> list[LimitViolation]:
        """Peaks above the limits given at construction (empty if none is exceeded).

        Peaks are the largest absolute world-frame components of the linear/angular velocity
        and acceleration, found by sampling each segment.  Raises ``ValueError`` if the
        trajectory was built without limits.
        """
        if self._limits is None:
            raise ValueError("check_limits() needs the trajectory to be built with limits")
        violations: dict[str, LimitViolation] = {}
        for index in range(len(self._segments)):
            for found in self.segment_violations(index, samples_per_segment):
                if (
                    found.limit_name not in violations
                    or found.peak > violations[found.limit_name].peak
                ):
                    violations[found.limit_name] = found
        return [violations[name] for name in _LIMIT_NAMES if name in violations]

    def segment_violations(self, index: int, samples: int = 200) -> list[LimitViolation]:
        """The peaks of segment ``index`` above the limits (building it if needed)."""
        if self._limits is None:
            raise ValueError("checking limits needs the trajectory to be built with limits")
        times, values = self._segment_derivatives(self._get_segment(index), samples)
        violations = []
        for name, value in zip(_LIMIT_NAMES, values, strict=True):
            component = np.max(np.abs(value), axis=1)
            k = int(np.argmax(component))
            limit = float(getattr(self._limits, name))
            if component[k] > limit * (1 + _LIMIT_TOLERANCE):
                violations.append(LimitViolation(name, float(component[k]), limit, float(times[k])))
        return violations

    def _segment_derivatives(
        self, segment: _Segment, samples: int
    ) -> tuple[Vector, tuple[Vector, Vector, Vector, Vector]]:
        """World-frame linear/angular velocity and acceleration at ``samples + 1`` times of a
        segment, all at once (what :meth:`_evaluate` gives one time at a time: commands are
        checked on the control thread, 200 Python evaluations per segment took ~6 ms)."""
        end = segment.start_time + segment.duration
        times = np.linspace(segment.start_time, end, samples + 1)
        powers = (times - segment.start_time)[:, None] ** _POWERS
        rate = (_FIRST * powers[:, :5]) @ segment.coefficients[1:]
        second = (_SECOND * powers[:, :4]) @ segment.coefficients[2:]
        phi = powers @ segment.coefficients[:, 3:]
        phi_dot, phi_ddot = rate[:, 3:], second[:, 3:]
        jacobian = _left_jacobians(phi)
        speed = np.linalg.norm(phi_dot, axis=1, keepdims=True)
        h = _RATE_STEP / np.maximum(speed, 1e-12)
        forward = _left_jacobians(phi + h * phi_dot)
        backward = _left_jacobians(phi - h * phi_dot)
        jacobian_rate = np.einsum("nij,nj->ni", forward - backward, phi_dot) / (2.0 * h)
        jacobian_rate[speed[:, 0] < 1e-12] = 0.0
        angular_velocity = np.einsum("nij,nj->ni", jacobian, phi_dot) @ segment.rotation.T
        angular_acceleration = (
            np.einsum("nij,nj->ni", jacobian, phi_ddot) + jacobian_rate
        ) @ segment.rotation.T
        values = [rate[:, :3], angular_velocity, second[:, :3], angular_acceleration]
        # like _evaluate: at rest before the start and at the end of the trajectory
        outside = (times <= self._knot_times[0]) | (times >= self._knot_times[-1])
        for value in values:
            value[outside] = 0.0
        return times, (values[0], values[1], values[2], values[3])

    def _evaluate(self, t: float, with_acceleration: bool) -> tuple[pin.SE3, Vector, Vector]:
        """Pose, twist and (if asked, else zeros) acceleration at absolute time ``t``."""
        acceleration = np.zeros(_DOFS)
        if t <= self._knot_times[0]:
            return pin.SE3(self._poses[0]), np.zeros(_DOFS), acceleration
        if t >= self._knot_times[-1]:
            return pin.SE3(self._poses[-1]), np.zeros(_DOFS), acceleration
        segment = self._get_segment(self.segment_index(t))
        tau = t - segment.start_time
        powers = tau**_POWERS
        value = powers @ segment.coefficients
        rate = (_FIRST * powers[:5]) @ segment.coefficients[1:]
        phi, phi_dot = value[3:], rate[3:]
        jacobian = _left_jacobian(phi)
        # w = R_i J_l(phi) phi_dot, since R = R_i exp3(phi) and R_i is constant on the segment.
        twist = np.concatenate((rate[:3], segment.rotation @ (jacobian @ phi_dot)))
        pose = pin.SE3(segment.rotation @ pin.exp3(phi), value[:3])
        if with_acceleration:
            second = (_SECOND * powers[:4]) @ segment.coefficients[2:]
            angular = jacobian @ second[3:] + _jacobian_rate(_left_jacobian, phi, phi_dot)
            acceleration = np.concatenate((second[:3], segment.rotation @ angular))
        return pose, twist, acceleration
