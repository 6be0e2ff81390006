"""Bound constraints on joint velocities: joint position limits and velocity limits."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, Role, TaskKind, TaskType
from cartesio_cli.tasks.base import StackItem, builtin_type, floating_base_mask

#: Fastest joint velocity limit a stack may set (rad/s, m/s): a wheel at 100 rad/s is fast.
MAX_JOINT_VELOCITY = 1e3


class BoundConstraint(StackItem):
    """Fills velocity bounds ``lb <= v <= ub`` each tick (intersected with other bounds)."""

    kind = "Bounds"
    role = Role.BOUND

    def _dof(self, joint: str) -> int:
        return self._joint_indices([joint], "limits")[0]

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        """Tighten ``lb``/``ub`` in place."""
        raise NotImplementedError


class JointLimitsConstraint(BoundConstraint):
    """Keep joint positions within limits: ``s (q_min - q)/dt <= v <= s (q_max - q)/dt``."""

    kind = TaskKind.JOINT_LIMITS

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.q_lower = robot.q_lower.copy()
        self.q_upper = robot.q_upper.copy()
        limits: dict[str, tuple[float, float]] = spec.params["limits"]
        limited = set(robot.limited_v.tolist())
        for joint, (lo, hi) in limits.items():
            iv = self._dof(joint)
            if iv not in limited:
                raise spec.error(f"joint '{joint}' has no position limits to override", "limits")
            self.q_lower[iv], self.q_upper[iv] = lo, hi
        self.v_idx = robot.limited_v
        self.q_idx = robot.limited_q

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        q = self.robot.q[self.q_idx]
        s = self.spec.params["bound_scaling"] / dt
        iv = self.v_idx
        lower, upper = self.q_lower[iv], self.q_upper[iv]
        lower -= q
        lower *= s
        upper -= q
        upper *= s
        lb[iv] = np.maximum(lb[iv], lower, out=lower)
        ub[iv] = np.minimum(ub[iv], upper, out=upper)


class VelocityLimitsConstraint(BoundConstraint):
    """``|v| <= s * v_max`` for every actuated joint (the floating base is free)."""

    kind = TaskKind.VELOCITY_LIMITS

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        v_max = robot.v_max.copy()
        limits = spec.params["limits"]
        actuated = ~floating_base_mask(robot)
        if isinstance(limits, float):
            v_max[actuated] = limits
        elif isinstance(limits, dict):
            for joint, value in limits.items():
                v_max[self._dof(joint)] = value
        v_max[~actuated] = np.inf
        self.v_max = v_max * spec.params["bound_scaling"]

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        np.maximum(lb, -self.v_max, out=lb)
        np.minimum(ub, self.v_max, out=ub)


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _position_limits(value: Any, key: str) -> dict[str, tuple[float, float]]:
    if not isinstance(value, dict):
        raise CartesioError(f"expected a joint -> [min, max] map, got {rules.quote(value)}")
    out: dict[str, tuple[float, float]] = {}
    for joint, pair in value.items():
        if (
            not (isinstance(pair, list) and len(pair) == 2 and all(_finite(x) for x in pair))
            or not pair[0] <= pair[1]
        ):
            raise CartesioError(
                f"joint '{joint}': expected [min, max] with min <= max, got {rules.quote(pair)}"
            )
        out[str(joint)] = (float(pair[0]), float(pair[1]))
    return out


def _velocity_limits(value: Any, key: str) -> float | dict[str, float] | None:
    def positive(x: Any) -> bool:
        return _finite(x) and 0 < x <= MAX_JOINT_VELOCITY

    if positive(value):
        return float(value)
    if isinstance(value, dict) and all(positive(v) for v in value.values()):
        return {str(k): float(v) for k, v in value.items()}
    raise CartesioError(
        f"expected a finite positive number (rad/s or m/s, at most {MAX_JOINT_VELOCITY:g}) "
        f"or a joint -> limit map, got {rules.quote(value)}"
    )


BOUND_SCALING = Key(
    lambda v, k: rules.number(v, k, 0.0, 1.0),
    1.0,
    "fraction of the distance to a limit (or of the velocity limit) usable in one period",
)


def _limits_type(implementation: type[BoundConstraint], *, limits: Key, summary: str) -> TaskType:
    """The record of a limits constraint: its ``limits`` key and :data:`BOUND_SCALING`."""
    keys = {"limits": limits, "bound_scaling": BOUND_SCALING}
    return builtin_type(implementation, Reference.NONE, summary=summary, keys=keys)


JOINT_LIMITS_TYPE = _limits_type(
    JointLimitsConstraint,
    limits=Key(_position_limits, {}, "joint -> [min, max] overriding the URDF's"),
    summary="joint position limits as velocity bounds",
)
VELOCITY_LIMITS_TYPE = _limits_type(
    VelocityLimitsConstraint,
    limits=Key(_velocity_limits, None, "one limit for every joint, or joint -> limit"),
    summary="joint velocity limits as bounds",
)
