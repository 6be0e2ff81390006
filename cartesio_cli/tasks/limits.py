"""Bound constraints on joint velocities: joint position limits and velocity limits."""

from __future__ import annotations

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.tasks.base import floating_base_mask


class BoundConstraint:
    """Fills velocity bounds ``lb <= v <= ub`` each tick (intersected with other bounds)."""

    kind = "Bounds"

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        self.spec = spec
        self.robot = robot
        self.name = spec.name
        self.label = spec.label
        self.active = spec.active

    def _dof(self, joint: str) -> int:
        try:
            return self.robot.dof_index(joint)
        except CartesioError as exc:
            raise self.spec.error(exc.message, "limits", suggestions=exc.suggestions) from None

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        """Tighten ``lb``/``ub`` in place."""
        raise NotImplementedError


class JointLimitsConstraint(BoundConstraint):
    """Keep joint positions within limits: ``s (q_min - q)/dt <= v <= s (q_max - q)/dt``."""

    kind = "JointLimits"

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.q_lower = robot.q_lower.copy()
        self.q_upper = robot.q_upper.copy()
        limits: dict[str, tuple[float, float]] = spec.limits or {}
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
        s = self.spec.bound_scaling / dt
        iv = self.v_idx
        lb[iv] = np.maximum(lb[iv], s * (self.q_lower[iv] - q))
        ub[iv] = np.minimum(ub[iv], s * (self.q_upper[iv] - q))


class VelocityLimitsConstraint(BoundConstraint):
    """``|v| <= s * v_max`` for every actuated joint (the floating base is free)."""

    kind = "VelocityLimits"

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        v_max = robot.v_max.copy()
        limits = spec.limits
        actuated = ~floating_base_mask(robot)
        if isinstance(limits, float):
            v_max[actuated] = limits
        elif isinstance(limits, dict):
            for joint, value in limits.items():
                v_max[self._dof(joint)] = value
        v_max[~actuated] = np.inf
        self.v_max = v_max * spec.bound_scaling

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        np.maximum(lb, -self.v_max, out=lb)
        np.minimum(ub, self.v_max, out=ub)
