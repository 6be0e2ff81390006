"""Kinematic limits of a Cartesian reference, and the record of a trajectory exceeding them."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Real

__all__ = ["LimitViolation", "MotionLimits"]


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
