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
#: A joint this close to its (shrunk) limit, or past it, is "held" there (rad or m): the
#: damper brings a joint pressed on its limit within 1 mrad in a few periods.
HELD_DISTANCE = 1e-3
#: Most joint names a status sentence lists ("... and 3 more").
HELD_NAMES_SHOWN = 3
#: Largest joint-limit margin a stack may give (rad or m); each joint's range bounds it too.
MAX_MARGIN = math.pi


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
    """Keep joint positions within limits shrunk by ``margin`` (MoveIt Servo's
    ``joint_limit_margins``): with ``q̲ = q_min + margin``, ``q̄ = q_max − margin`` and
    ``s = bound_scaling``, the velocity damper::

        s (q̲ − q)/dt <= v <= s (q̄ − q)/dt

    A joint inside the margin (it started there) is not pushed out: the bound toward its
    limit becomes ``min(s (q_max − q)/dt, 0)`` (it may not go further; beyond the limit
    itself it is driven back as without a margin) and the bound away is unchanged, so
    ``lb <= ub`` always (the margin is less than half of every range).
    """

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
        self.margin: float = spec.params["margin"]
        self._check_margin()
        #: Joints within :data:`HELD_DISTANCE` of their shrunk limit (or past it) at the last
        #: tick, by velocity index.
        self.held = np.zeros(0, dtype=int)

    def _check_margin(self) -> None:
        """The margin must leave every limited joint some range: less than half of it."""
        if self.margin <= 0.0:
            return
        iv = self.v_idx
        half = (self.q_upper[iv] - self.q_lower[iv]) / 2
        narrow = np.flatnonzero(self.margin >= half)
        if len(narrow):
            k = int(narrow[0])
            joint = self.robot.dof_names[iv[k]]
            lo, hi = self.q_lower[iv[k]], self.q_upper[iv[k]]
            raise self.spec.error(
                f"margin ({self.margin:g}) must be smaller than half the range of joint "
                f"'{joint}' ([{lo:g}, {hi:g}]: {half[k]:g})",
                "margin",
            )

    def apply(self, lb: np.ndarray, ub: np.ndarray, dt: float) -> None:
        q = self.robot.q[self.q_idx]
        s = self.spec.params["bound_scaling"] / dt
        iv, margin = self.v_idx, self.margin
        lower, upper = self.q_lower[iv], self.q_upper[iv]  # copies (fancy indexing)
        lower -= q  # the distances to the limits, signed: lower < 0 < upper within them
        upper -= q
        if margin > 0.0:
            self._record_held(lower + margin, upper - margin)
            # Inside the margin the bound toward the limit is min(s·distance to the limit,
            # 0): zero within the limit, pushed back beyond it as without a margin.
            np.minimum(lower + margin, np.maximum(lower, 0.0), out=lower)
            np.maximum(upper - margin, np.minimum(upper, 0.0), out=upper)
        else:
            self._record_held(lower, upper)
        lower *= s
        upper *= s
        lb[iv] = np.maximum(lb[iv], lower, out=lower)
        ub[iv] = np.minimum(ub[iv], upper, out=upper)

    def apply_braking(self, lb: np.ndarray, ub: np.ndarray) -> None:
        """Tighten bounds on the next velocity so that every joint can still stop before its
        (shrunk) limit at the deceleration ``limits_acc``: ``|v| <= √(2 a d)`` towards a limit
        at distance ``d`` (the acceleration controller's bounds; the velocity IK stops at the
        limit in one period, which only a velocity-controlled joint can)."""
        q = self.robot.q[self.q_idx]
        iv, margin = self.v_idx, self.margin
        twice_a = 2.0 * self.spec.params["limits_acc"]
        up = np.sqrt(twice_a * np.maximum(self.q_upper[iv] - margin - q, 0.0))
        down = np.sqrt(twice_a * np.maximum(q - self.q_lower[iv] - margin, 0.0))
        ub[iv] = np.minimum(ub[iv], up)
        lb[iv] = np.maximum(lb[iv], -down)

    def _record_held(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Note the joints at (or past) their shrunk limits: ``lower``/``upper`` are the
        signed distances to them."""
        self.held = self.v_idx[(lower >= -HELD_DISTANCE) | (upper <= HELD_DISTANCE)]

    def safety_status(self) -> str | None:
        """Names the joints held at their limit margin (or limit) at the last tick."""
        if not (self.active and len(self.held)):
            return None
        names = [self.robot.dof_names[i] for i in self.held]
        shown = ", ".join(names[:HELD_NAMES_SHOWN])
        if len(names) > HELD_NAMES_SHOWN:
            shown += f" and {len(names) - HELD_NAMES_SHOWN} more"
        what = "limit margin" if self.margin > 0 else "limit"
        held = f"held at its {what}" if len(names) == 1 else f"held at their {what}s"
        return f"{self.label}: {shown} {held}"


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


def _margin(value: Any, key: str) -> float:
    return rules.number(value, f"{key} (rad or m)", 0.0, MAX_MARGIN)


def _limits_type(
    implementation: type[BoundConstraint],
    *,
    limits: Key,
    summary: str,
    extra: dict[str, Key] | None = None,
) -> TaskType:
    """The record of a limits constraint: its ``limits`` key, :data:`BOUND_SCALING` and any
    ``extra`` keys."""
    keys = {"limits": limits, "bound_scaling": BOUND_SCALING, **(extra or {})}
    return builtin_type(implementation, Reference.NONE, summary=summary, keys=keys)


JOINT_LIMITS_TYPE = _limits_type(
    JointLimitsConstraint,
    limits=Key(_position_limits, {}, "joint -> [min, max] overriding the URDF's"),
    summary="joint position limits as velocity bounds",
    extra={
        "margin": Key(
            _margin,
            0.0,
            "joints stop this far short of their limits (rad or m; MoveIt Servo's"
            " joint_limit_margins)",
        ),
        "limits_acc": Key(
            lambda v, k: rules.positive(v, k, 1e6),
            1000.0,
            "the deceleration [rad/s² or m/s²] joints can brake with before their limits"
            " (acceleration controller; CartesI/O's)",
        ),
    },
)
VELOCITY_LIMITS_TYPE = _limits_type(
    VelocityLimitsConstraint,
    limits=Key(_velocity_limits, None, "one limit for every joint, or joint -> limit"),
    summary="joint velocity limits as bounds",
)
