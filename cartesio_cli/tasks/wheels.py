"""Wheel tasks of wheeled-legged robots: pure rolling and ankle steering (CENTAURO).

``WheelRolling`` (CartesI/O's name) asks that the wheel's *material* point touching the
ground does not move: the wheel spins without slipping forward and without sliding sideways.
Its rows are the velocity of that point along the wheel's rolling direction, its lateral
direction (and, with ``include_z_axis``, the contact normal); the wheel spin joint is an
ordinary IK variable, so the solver turns the wheel as the leg moves over the ground.
Listed under ``constraints`` it is a hard equality, in a level a soft task.

``CentauroSteering`` turns the steering joint above a wheel (the ankle yaw) so that the
wheel's rolling direction follows the velocity the wheel is asked to move with: pure rolling
forbids sideways motion, so a wheel has to face where it goes before it can go there.

YAML keys (besides the common ones)::

    Rolling1: {type: WheelRolling, wheel_name: wheel_1, wheel_radius: 0.124,
               contact_plane_normal: [0, 0, 1], include_z_axis: false}
    Steering1: {type: CentauroSteering, wheel_name: wheel_1, max_steering_speed: 3.0,
                deadzone: 0.01, hysteresis: 0.2, contact_plane_normal: [0, 0, 1]}

``wheel_name`` is the link that spins with the wheel joint, with its origin on the wheel axis
at the centre of the tread (true of URDFs built the usual way); ``wheel_radius`` in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import Task, builtin_type
from cartesio_cli.validation import quote

__all__ = [
    "ROLLING_TYPE",
    "STEERING_TYPE",
    "SteeringParams",
    "SteeringTask",
    "VelocitySource",
    "WheelRollingParams",
    "WheelRollingTask",
]

#: A steering joint's axis is within ~25° of the contact normal (cos 25° ≈ 0.9): a yaw axis,
#: whereas the legs' pitch and the wheel's spin axes are near-perpendicular to the normal.
STEERING_AXIS_COS = 0.9

VelocitySource = Callable[[float, int], "np.ndarray | None"]
"""``source(dt, tick)`` -> desired world velocity (3,) of a wheel's contact point, or None."""


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` for 3-vectors (``np.cross`` costs ~20 µs of overhead per call)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _normalized(v: np.ndarray) -> np.ndarray:
    return v / max(math.sqrt(float(v @ v)), 1e-12)


def _unit_normal(value: Any, key: str) -> tuple[float, float, float]:
    ok = (
        isinstance(value, list | tuple)
        and len(value) == 3
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    )
    norm = float(np.linalg.norm(value)) if ok else 0.0
    if not ok or not math.isfinite(norm) or norm < 1e-9:
        raise CartesioError(f"expected a non-zero 3-vector, got {quote(value)}")
    n = np.asarray(value, dtype=float) / norm
    return (float(n[0]), float(n[1]), float(n[2]))


def _positive(value: Any, key: str) -> float:
    if not rules.is_real(value) or not value > 0:
        raise CartesioError(f"expected a positive number, got {quote(value)}")
    if not math.isfinite(value):
        raise CartesioError(f"expected a finite number, got {quote(value)}")
    return float(value)


def _non_negative(value: Any, key: str) -> float:
    if not rules.is_real(value) or not value >= 0:
        raise CartesioError(f"expected a number >= 0, got {quote(value)}")
    if not math.isfinite(value):
        raise CartesioError(f"expected a finite number, got {quote(value)}")
    return float(value)


def _interval(value: Any, key: str) -> tuple[float, float]:
    if not (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
        and value[0] <= value[1]
    ):
        raise CartesioError(f"expected [low, high], got {quote(value)}")
    return (float(value[0]), float(value[1]))


@dataclass(frozen=True)
class WheelRollingParams:
    """Keys of a ``WheelRolling`` task (see :data:`ROLLING_TYPE`)."""

    wheel_name: str
    wheel_radius: float
    contact_plane_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    include_z_axis: bool = False


@dataclass(frozen=True)
class SteeringParams:
    """Keys of a ``CentauroSteering`` task.

    ``max_steering_speed`` (rad/s) bounds the steering command; below ``deadzone`` (m/s) of
    desired wheel speed the steering angle is held; the wheel keeps rolling the same way
    (forwards or backwards) unless turning the other way saves more than ``hysteresis`` rad.
    """

    wheel_name: str
    max_steering_speed: float = 3.0
    deadzone: float = 0.01
    hysteresis: float = 0.2
    contact_plane_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    @classmethod
    def of(cls, spec: TaskSpec) -> SteeringParams:
        """The parameters of a parsed spec (CartesI/O's ``hysteresis_comparator`` pair, when
        given, sets ``hysteresis`` to its width)."""
        keys = dict(spec.params)
        pair = keys.pop("hysteresis_comparator")
        if pair is not None:
            keys["hysteresis"] = pair[1] - pair[0]
        return cls(**keys)


def _check_hysteresis(spec: TaskSpec) -> None:
    hysteresis = SteeringParams.of(spec).hysteresis
    if not 0 <= hysteresis < math.pi:
        key = (
            "hysteresis"
            if spec.params["hysteresis_comparator"] is None
            else "hysteresis_comparator"
        )
        raise spec.error(f"expected a number in [0, pi), got {quote(hysteresis)}", key)


# --------------------------------------------------------------------------- geometry


class _Wheel:
    """A wheel link, its spin joint and the geometry of its ground contact."""

    def __init__(self, task: Task, wheel_name: str, normal: tuple[float, float, float]) -> None:
        robot = task.robot
        self.frame_id = task.check_link("wheel_name", wheel_name)
        model = robot.model
        joint_id = int(model.frames[self.frame_id].parentJoint)
        joint = model.joints[joint_id]
        if joint_id < 1 or joint.nv != 1 or (robot.floating_base and joint_id == 1):
            raise task.spec.error(
                f"link '{wheel_name}' does not hang from a 1-dof (spin) joint", "wheel_name"
            )
        self.spin_joint = str(model.names[joint_id])
        self.spin_dof = int(joint.idx_v)
        self.normal = np.asarray(normal, dtype=float)
        self.robot = robot

    def axes(self, jacobian: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Spin axis, rolling direction and lateral direction (world), for the current state.

        The rolling direction is where the wheel goes for a positive spin; the lateral one is
        the spin axis projected on the contact plane.
        """
        axis = _normalized(jacobian[3:, self.spin_dof])
        n = self.normal
        lateral = _normalized(axis - float(axis @ n) * n)
        return axis, _cross(lateral, n), lateral

    def contact_offset(self, axis: np.ndarray, radius: float) -> np.ndarray:
        """Vector from the wheel centre to the contact point (world)."""
        return radius * _normalized(-self.normal + float(axis @ self.normal) * axis)


class WheelRollingTask(Task):
    """Pure rolling without side slip: the wheel's contact point has zero velocity.

    Rows: velocity of the wheel's material point at the contact along [rolling direction,
    lateral direction (, contact normal with ``include_z_axis``)]; the reference is zero.
    :attr:`rows_world` holds those directions (world frame) after each :meth:`compute`.
    """

    kind = TaskKind.WHEEL_ROLLING

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        self.params = WheelRollingParams(**spec.params)
        self.full_size = 3 if self.params.include_z_axis else 2
        super().__init__(spec, robot)
        self.wheel = _Wheel(self, self.params.wheel_name, self.params.contact_plane_normal)
        self.contact_point = np.zeros(3)
        self.rows_world = np.zeros((self.full_size, 3))
        self.compute()

    def compute(self) -> None:
        robot, wheel = self.robot, self.wheel
        jacobian = robot.jacobian(wheel.frame_id, -1)
        axis, forward, lateral = wheel.axes(jacobian)
        offset = wheel.contact_offset(axis, self.params.wheel_radius)
        self.contact_point = robot.data.oMf[wheel.frame_id].translation + offset
        directions = self.rows_world
        directions[0], directions[1] = forward, lateral
        if self.full_size == 3:
            directions[2] = wheel.normal
        contact_jacobian = jacobian[:3] - _skew(offset) @ jacobian[3:]
        np.matmul(directions, contact_jacobian, out=self.J)
        self.e[:] = 0.0


class SteeringTask(Task):
    """Drive the steering joint above a wheel towards the heading of its desired velocity.

    One row, on the steering joint: ``q̇ = clip(λ/dt · (q_target - q), ±max_steering_speed)``.
    ``velocity_source(dt, tick)`` gives the velocity the wheel's contact point should have
    (world); by default the contact point's velocity over the last tick (what the previous
    solution did, as CartesI/O's steering does). The wheel controller feeds it the motion its
    waist reference asks for instead, so the wheels turn before the waist is asked to move.
    """

    kind = TaskKind.CENTAURO_STEERING
    full_size = 1

    def __init__(
        self, spec: TaskSpec, robot: RobotModel, velocity_source: VelocitySource | None = None
    ) -> None:
        self.params = SteeringParams.of(spec)
        super().__init__(spec, robot)
        self.wheel = _Wheel(self, self.params.wheel_name, self.params.contact_plane_normal)
        self.steering_joint, self.steering_dof = self._steering_joint()
        joint = robot.model.joints[robot.model.getJointId(self.steering_joint)]
        self._q_index = int(joint.idx_q)
        self.J[0, self.steering_dof] = 1.0
        self.velocity_source: VelocitySource = velocity_source or self._finite_difference
        self.target = float(robot.q[self._q_index])
        self.heading_error = 0.0
        self._dt = 1e-3
        self._previous_contact: np.ndarray | None = None
        self._basis = self._plane_basis(self.wheel.normal)

    # ------------------------------------------------------------------ setup
    def _steering_joint(self) -> tuple[str, int]:
        """The first 1-dof joint above the wheel whose axis is along the contact normal."""
        robot = self.robot
        model = robot.model
        jacobian = robot.jacobian(self.wheel.frame_id, -1)
        joint_id = int(model.parents[int(model.frames[self.wheel.frame_id].parentJoint)])
        first = 2 if robot.floating_base else 1
        while joint_id >= first:
            joint = model.joints[joint_id]
            if joint.nv == 1:
                axis = jacobian[3:, joint.idx_v]
                if abs(float(axis @ self.wheel.normal)) > STEERING_AXIS_COS * float(
                    np.linalg.norm(axis)
                ):
                    return str(model.names[joint_id]), int(joint.idx_v)
            joint_id = int(model.parents[joint_id])
        raise self.spec.error(
            f"no steering joint (axis along the contact normal) above '{self.params.wheel_name}'",
            "wheel_name",
        )

    @staticmethod
    def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Two unit vectors spanning the contact plane (the first from the most orthogonal axis)."""
        candidates = np.eye(3)
        e1 = candidates[int(np.argmin(np.abs(candidates @ n)))]
        e1 = e1 - float(e1 @ n) * n
        e1 /= float(np.linalg.norm(e1))
        return e1, np.cross(n, e1)

    # ------------------------------------------------------------------ velocity sources
    def wheel_centre(self) -> np.ndarray:
        """The wheel centre (world) for the current state: on the steering axis, it moves
        like the contact point in the contact plane."""
        return self.robot.data.oMf[self.wheel.frame_id].translation.copy()

    def _finite_difference(self, dt: float, tick: int) -> np.ndarray | None:
        point = self.wheel_centre()
        previous, self._previous_contact = self._previous_contact, point.copy()
        return None if previous is None else (point - previous) / dt

    # ------------------------------------------------------------------ per tick
    def heading(self, jacobian: np.ndarray | None = None) -> float:
        """Angle of the wheel's rolling direction in the contact plane (rad)."""
        if jacobian is None:
            jacobian = self.robot.jacobian(self.wheel.frame_id, -1)
        _, forward, _ = self.wheel.axes(jacobian)
        e1, e2 = self._basis
        return math.atan2(float(forward @ e2), float(forward @ e1))

    def _update_target(self, velocity: np.ndarray | None) -> None:
        if velocity is None:
            return
        n = self.wheel.normal
        planar = velocity - float(velocity @ n) * n
        if math.sqrt(float(planar @ planar)) <= self.params.deadzone:
            return  # too slow to tell a direction: hold the steering angle
        e1, e2 = self._basis
        wanted = math.atan2(float(planar @ e2), float(planar @ e1))
        q = float(self.robot.q[self._q_index])
        jacobian = self.robot.jacobian(self.wheel.frame_id, -1)
        sign = 1.0 if float(jacobian[3:, self.steering_dof] @ n) >= 0 else -1.0
        delta = _wrap(wanted - self.heading(jacobian))
        forward_target = q + sign * delta  # roll forwards
        backward_target = q + sign * _wrap(delta + math.pi)  # roll backwards
        same_sense = min((forward_target, backward_target), key=lambda t: abs(t - self.target))
        shortest = min((forward_target, backward_target), key=lambda t: abs(t - q))
        choice = same_sense
        if abs(shortest - q) + self.params.hysteresis < abs(same_sense - q):
            choice = shortest
        lo = self.robot.q_lower[self.steering_dof]
        hi = self.robot.q_upper[self.steering_dof]
        for candidate in (choice, backward_target, forward_target):
            if lo <= candidate <= hi:
                self.target = candidate
                return

    def update(self, dt: float, tick: int) -> None:
        self._dt = dt
        super().update(dt, tick)
        limit = self.params.max_steering_speed
        np.clip(self.b, -limit, limit, out=self.b)

    def compute(self) -> None:
        self._update_target(self.velocity_source(self._dt, self._tick))
        q = float(self.robot.q[self._q_index])
        self.e[0] = self.target - q
        self.heading_error = abs(self.e[0])

    def reset_reference(self) -> None:
        self.target = float(self.robot.q[self._q_index])
        self._previous_contact = None


def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


_NORMAL = Key(_unit_normal, (0.0, 0.0, 1.0), "the ground's normal (world)")
ROLLING_TYPE = builtin_type(
    WheelRollingTask,
    Reference.NONE,
    keys={
        "wheel_name": Key(rules.name, help="the link spinning with the wheel, origin on its axis"),
        "wheel_radius": Key(_positive, help="metres"),
        "contact_plane_normal": _NORMAL,
        "include_z_axis": Key(rules.boolean, False, "also a row along the contact normal"),
    },
    summary="a wheel rolls without slipping",
)
STEERING_TYPE = builtin_type(
    SteeringTask,
    Reference.NONE,
    keys={
        "wheel_name": Key(rules.name, help="the wheel link below the steering joint"),
        "max_steering_speed": Key(_positive, 3.0, "rad/s"),
        "deadzone": Key(_non_negative, 0.01, "m/s of wheel speed below which steering holds"),
        "hysteresis": Key(_non_negative, 0.2, "rad saved before reversing the rolling sense"),
        "hysteresis_comparator": Key(_interval, None, "CartesI/O's [low, high]: its width"),
        "contact_plane_normal": _NORMAL,
    },
    check=_check_hysteresis,
    summary="the steering joint turns a wheel towards where it is asked to move",
)
