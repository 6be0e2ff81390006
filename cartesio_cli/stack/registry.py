"""The task registry: one :class:`TaskType` record per stack ``type:``, read by every layer.

A record says what a type is (a task of rows ``A v ≈ b``, bounds on ``v``, or inequality rows
``h_l <= G v <= h_u`` shared by every level), which YAML keys it takes besides the common ones
(each with its validation rule and default), which reference the CartesianInterface offers for
it (a pose, a point, a posture, none: this decides the interface handle, the ROS 2 endpoints,
the REPL variable, the web marker) and which class implements it. The stack loader, the
controller's task factory, the interface, the ROS server, the REPL and the web page all read
the record, so adding a type is one module (the class and its record) plus its test: see
``docs/extending.md``.

Built-in types are listed in :data:`BUILTIN` (their records live next to their classes, under
``cartesio_cli.tasks``, and load on first use); other packages add types through the entry-point
group ``cartesio.tasks`` or :func:`register_task_type`.
"""

from __future__ import annotations

import copy
import importlib
import importlib.metadata
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from cartesio_cli.errors import CartesioError, close_matches

GROUP = "cartesio.tasks"


class TaskKind(StrEnum):
    """The built-in task types, by their stack ``type:`` (CartesI/O's names)."""

    CARTESIAN = "Cartesian"
    COM = "Com"
    ANGULAR_MOMENTUM = "AngularMomentum"
    POSTURAL = "Postural"
    GAZE = "Gaze"
    SUBTASK = "Subtask"
    WHEEL_ROLLING = "WheelRolling"
    CENTAURO_STEERING = "CentauroSteering"
    JOINT_LIMITS = "JointLimits"
    VELOCITY_LIMITS = "VelocityLimits"
    COLLISION_CONSTRAINT = "CollisionConstraint"
    COLLISION_TASK = "CollisionTask"
    TORQUE_LIMITS = "TorqueLimits"
    INTERACTION = "Interaction"
    FORCE = "Force"
    DYNAMIC_FEASIBILITY = "DynamicFeasibility"
    FRICTION_CONE = "FrictionCone"
    COP = "CoP"
    NORMAL_TORQUE = "NormalTorque"
    FORCE_LIMITS = "ForceLimits"


class Role(StrEnum):
    """Where a type may stand in a stack."""

    TASK = "task"  # rows A v ≈ b: in a level (soft), or under `constraints` (an equality)
    BOUND = "bound"  # lower/upper bounds on v: under `constraints` only
    INEQUALITY = "inequality"  # rows h_l <= G v <= h_u shared by every level: `constraints` only

    @property
    def constraint_only(self) -> bool:
        """Whether a type of this role may only be listed under ``constraints``."""
        return self is not Role.TASK


class Reference(StrEnum):
    """The reference the CartesianInterface offers for a type's tasks."""

    POSE = "pose"  # a link pose: pose and velocity references, waypoints, base link
    GAZE = "gaze"  # a pose reference whose position is the point to look at
    POINT = "point"  # a world point (the centre of mass): position and velocity references
    POSTURE = "posture"  # joint positions
    NONE = "none"  # activation, gain and weight only

    @property
    def takes_pose(self) -> bool:
        """Whether the reference is a pose (``set_pose_reference``, waypoints, base link)."""
        return self in (Reference.POSE, Reference.GAZE)

    @property
    def position_only(self) -> bool:
        """Whether only the reference's position matters (a point marker, not a frame)."""
        return self in (Reference.GAZE, Reference.POINT)

    @property
    def moves_in_space(self) -> bool:
        """Whether the reference is a point or pose in space (markers, jogging, streams)."""
        return self in (Reference.POSE, Reference.GAZE, Reference.POINT)


REQUIRED: Any = object()
"""The default of a key the YAML must give."""

Rule = Callable[[Any, str], Any]
"""``rule(value, key) -> parsed value``; raises :class:`CartesioError` for a bad value."""


@dataclass(frozen=True)
class Key:
    """One type-specific YAML key: its rule, its default (or :data:`REQUIRED`), its meaning."""

    rule: Rule
    default: Any = REQUIRED
    help: str = ""

    @property
    def required(self) -> bool:
        """Whether a stack must give this key."""
        return self.default is REQUIRED


@dataclass(frozen=True)
class TaskType:
    """What a stack ``type:`` is; see the module docstring.

    ``implementation`` is built as ``cls(spec, robot)`` (with ``parent_key``:
    ``cls(spec, robot, parent_task)``). ``rows_are_joints`` types take joint-named weights and
    no ``indices`` (they select joints with ``disabled_joints``). ``check(spec)`` runs after the
    keys are parsed, for rules that tie several keys together. ``force_reference`` types'
    tasks implement :class:`~cartesio_cli.tasks.references.ForceReferenced` and offer the
    force API (``set_force_reference``) next to their reference's.
    """

    name: str
    role: Role
    reference: Reference
    implementation: type
    keys: Mapping[str, Key] = field(default_factory=dict)
    summary: str = ""
    parent_key: str | None = None
    rows_are_joints: bool = False
    check: Callable[[Any], None] | None = None
    force_reference: bool = False  # its tasks also take a wrench reference (the force API)

    def parse_keys(self, raw: Mapping[str, Any], fail: Callable[[str, str], Exception]) -> dict:
        """The type-specific keys of ``raw`` parsed by their rules, defaults filled in.

        ``fail(message, key)`` makes the error to raise (located at the key in its file).
        """
        params: dict[str, Any] = {}
        for key, spec in self.keys.items():
            if key not in raw:
                if spec.required:
                    raise fail(f"a {self.name} task needs '{key}'", key)
                params[key] = copy.copy(spec.default)  # a mutable default is not shared
                continue
            try:
                params[key] = spec.rule(raw[key], key)
            except CartesioError as exc:
                raise fail(exc.message, key) from None
        return params


#: The built-in types: where each record is defined (loaded on first use).
BUILTIN: dict[str, str] = {
    TaskKind.CARTESIAN: "cartesio_cli.tasks.cartesian:TASK_TYPE",
    TaskKind.COM: "cartesio_cli.tasks.com:TASK_TYPE",
    TaskKind.ANGULAR_MOMENTUM: "cartesio_cli.tasks.momentum:TASK_TYPE",
    TaskKind.POSTURAL: "cartesio_cli.tasks.postural:TASK_TYPE",
    TaskKind.GAZE: "cartesio_cli.tasks.gaze:TASK_TYPE",
    TaskKind.SUBTASK: "cartesio_cli.tasks.subtask:TASK_TYPE",
    TaskKind.WHEEL_ROLLING: "cartesio_cli.tasks.wheels:ROLLING_TYPE",
    TaskKind.CENTAURO_STEERING: "cartesio_cli.tasks.wheels:STEERING_TYPE",
    TaskKind.JOINT_LIMITS: "cartesio_cli.tasks.limits:JOINT_LIMITS_TYPE",
    TaskKind.VELOCITY_LIMITS: "cartesio_cli.tasks.limits:VELOCITY_LIMITS_TYPE",
    TaskKind.COLLISION_CONSTRAINT: "cartesio_cli.tasks.collision:CONSTRAINT_TYPE",
    TaskKind.TORQUE_LIMITS: "cartesio_cli.tasks.dynamics:TORQUE_LIMITS_TYPE",
    TaskKind.INTERACTION: "cartesio_cli.tasks.interaction:TASK_TYPE",
    TaskKind.FORCE: "cartesio_cli.tasks.contacts:FORCE_TYPE",
    TaskKind.DYNAMIC_FEASIBILITY: "cartesio_cli.tasks.contacts:DYNAMIC_FEASIBILITY_TYPE",
    TaskKind.FRICTION_CONE: "cartesio_cli.tasks.contacts:FRICTION_CONE_TYPE",
    TaskKind.COP: "cartesio_cli.tasks.contacts:COP_TYPE",
    TaskKind.NORMAL_TORQUE: "cartesio_cli.tasks.contacts:NORMAL_TORQUE_TYPE",
    TaskKind.FORCE_LIMITS: "cartesio_cli.tasks.contacts:FORCE_LIMITS_TYPE",
    TaskKind.COLLISION_TASK: "cartesio_cli.tasks.collision:TASK_TYPE",
}
_registered: dict[str, TaskType] = {}
_plugins: dict[str, str] | None = None


def register_task_type(task_type: TaskType) -> None:
    """Add (or replace) a type, e.g. from a test or a script; packages use the entry points."""
    if not isinstance(task_type, TaskType):
        raise CartesioError(f"expected a TaskType record, got {type(task_type).__name__}")
    _registered[task_type.name] = task_type


def _load(name: str, target: str) -> TaskType:
    module, _, attribute = target.partition(":")
    try:
        record = getattr(importlib.import_module(module), attribute)
    except Exception as exc:  # a broken plugin must not take the loader down
        raise CartesioError(f"task type '{name}' ({target}) failed to load: {exc}") from None
    if not isinstance(record, TaskType) or record.name != name:
        raise CartesioError(f"task type '{name}' ({target}) is not a TaskType named '{name}'")
    _registered[name] = record
    return record


def _plugin_targets() -> dict[str, str]:
    global _plugins
    if _plugins is None:
        _plugins = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=GROUP)}
    return _plugins


def type_names() -> list[str]:
    """Every known type name: built-in, registered and from installed packages."""
    return sorted({*BUILTIN, *_registered, *_plugin_targets()})


def find_task_type(name: str) -> TaskType | None:
    """The record of type ``name``, or ``None`` if no built-in, registration or plugin has it."""
    if name in _registered:
        return _registered[name]
    target = BUILTIN.get(name) or _plugin_targets().get(name)
    return _load(name, target) if target else None


def task_type(name: str) -> TaskType:
    """The record of type ``name``; a clear error with close matches otherwise."""
    found = find_task_type(name) if isinstance(name, str) else None
    if found is None:
        names = type_names()
        raise CartesioError(
            f"unknown task type '{name}'", suggestions=close_matches(str(name), names)
        )
    return found


def takes_force_reference(type_name: str) -> bool:
    """Whether a type's tasks take a wrench reference (``False`` for a type this process
    does not know)."""
    try:
        found = find_task_type(type_name)
    except CartesioError:
        return False
    return found is not None and found.force_reference


def reference_of(type_name: str) -> Reference:
    """The reference of a type (``NONE`` for a type this process does not know, e.g. a
    plugin installed only where the controller runs)."""
    try:
        found = find_task_type(type_name)
    except CartesioError:
        return Reference.NONE
    return found.reference if found is not None else Reference.NONE
