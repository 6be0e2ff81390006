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

This module holds :class:`WaypointTrajectory` (timed waypoints, with its limit check); the
online filter is in :mod:`~cartesio_cli.interface.pose_filter`, the limits in
:mod:`~cartesio_cli.interface.motion_limits`, the SO(3) Jacobians in
:mod:`~cartesio_cli.interface.so3`. All public names are importable from here.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cartesio_cli.interface.motion_limits import LimitViolation, MotionLimits
from cartesio_cli.interface.pose_filter import OnlinePoseFilter
from cartesio_cli.interface.so3 import (
    jacobian_rate,
    left_jacobian,
    left_jacobian_rates,
    left_jacobians,
    right_jacobian,
)

__all__ = ["LimitViolation", "MotionLimits", "OnlinePoseFilter", "WaypointTrajectory"]

Vector = npt.NDArray[np.float64]

_DOFS = 6
_LIMIT_TOLERANCE = 1e-9  # relative slack of check_limits (rounding, not a margin)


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
        before sampling); the trajectory is the same either way.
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
        jacobian = right_jacobian(phi_end)
        end_rates = np.linalg.solve(jacobian, last.rotation.T @ velocities[index + 1, 3:])
        end_accelerations = np.linalg.solve(
            jacobian,
            last.rotation.T @ accelerations[index + 1, 3:]
            - jacobian_rate(right_jacobian, phi_end, end_rates),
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
        if t <= self._knot_times[0]:
            return pin.SE3(self._poses[0]), np.zeros(_DOFS)
        if t >= self._knot_times[-1]:
            return pin.SE3(self._poses[-1]), np.zeros(_DOFS)
        segment = self._get_segment(self.segment_index(t))
        powers = (t - segment.start_time) ** _POWERS
        value = powers @ segment.coefficients
        rate = (_FIRST * powers[:5]) @ segment.coefficients[1:]
        phi, phi_dot = value[3:], rate[3:]
        # w = R_i J_l(phi) phi_dot, since R = R_i exp3(phi) and R_i is constant on the segment.
        twist = np.concatenate((rate[:3], segment.rotation @ (left_jacobian(phi) @ phi_dot)))
        return pin.SE3(segment.rotation @ pin.exp3(phi), value[:3]), twist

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
        segment, all at once (the twists :meth:`sample` gives one time at a time, and their
        derivatives: 200 Python evaluations per segment took ~6 ms)."""
        end = segment.start_time + segment.duration
        times = np.linspace(segment.start_time, end, samples + 1)
        powers = (times - segment.start_time)[:, None] ** _POWERS
        rate = (_FIRST * powers[:, :5]) @ segment.coefficients[1:]
        second = (_SECOND * powers[:, :4]) @ segment.coefficients[2:]
        phi = powers @ segment.coefficients[:, 3:]
        phi_dot, phi_ddot = rate[:, 3:], second[:, 3:]
        jacobian = left_jacobians(phi)
        angular_velocity = np.einsum("nij,nj->ni", jacobian, phi_dot) @ segment.rotation.T
        angular_acceleration = (
            np.einsum("nij,nj->ni", jacobian, phi_ddot) + left_jacobian_rates(phi, phi_dot)
        ) @ segment.rotation.T
        values = [rate[:, :3], angular_velocity, second[:, :3], angular_acceleration]
        # like sample(): at rest before the start and at the end of the trajectory
        outside = (times <= self._knot_times[0]) | (times >= self._knot_times[-1])
        for value in values:
            value[outside] = 0.0
        return times, (values[0], values[1], values[2], values[3])
