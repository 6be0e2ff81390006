"""The task API, written once: one :class:`~typing.Protocol` per kind of reference.

Every client of a task offers the protocol of its type's
:class:`~cartesio_cli.stack.registry.Reference`: the in-process handles
(:mod:`.handles`), the threaded and ROS 2 proxies (``runtime/client.py``,
``ros/client.py``: one proxy class offering every kind's methods) and the REPL's variables
(which forward them). The runtime's command table (``runtime/commands.py``) is derived from
the *commands* below — the methods returning ``None`` — so a method added here is a command
everywhere, and ``tests/test_task_api.py`` fails when an implementation drifts (a method
missing, or its parameters differing).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from cartesio_cli.stack.registry import Reference


class TaskAPI(Protocol):
    """Every task: activation, gain, soft-priority weight, error."""

    name: str
    kind: str  # the stack's type name

    def set_active(self, active: bool) -> None:
        """Include the task in the problem (``True``) or leave it out."""
        ...

    def get_active(self) -> bool:
        """Whether the task is part of the problem."""
        ...

    def set_lambda(self, value: float) -> None:
        """Fraction of the error corrected per control period, in [0, 1]."""
        ...

    def get_lambda(self) -> float:
        """The task's gain."""
        ...

    def set_weight(self, weight: float | Sequence[float]) -> None:
        """Scalar or per-row weight (soft priority inside the level), >= 0."""
        ...

    def get_weight(self) -> np.ndarray:
        """Per-row weights."""
        ...

    def get_task_error(self) -> np.ndarray:
        """The selected rows of the task error at the last solve."""
        ...


class MotionTaskAPI(TaskAPI, Protocol):
    """A reference that moves in space (a pose, a gaze target, a point): online targets
    through a jerk-limited filter, waypoints, twists in velocity mode, reference limits."""

    def set_pose_reference(self, pose: pin.SE3) -> None:
        """Go to ``pose`` (in the base link), jerk-limited."""
        ...

    def set_waypoints(
        self, waypoints: Sequence[tuple[float, pin.SE3]], incremental: bool = False
    ) -> None:
        """Pass through timed poses (seconds from the start of the motion)."""
        ...

    def set_velocity_reference(self, twist: Sequence[float], frame: str | None = None) -> None:
        """Move at ``twist`` ([v, ω] in ``frame`` axes) until it expires (velocity mode)."""
        ...

    def abort(self) -> None:
        """Stop any motion: brake to rest within the limits, then hold."""
        ...

    def set_control_mode(self, mode: str) -> None:
        """``position``, ``velocity`` or ``disabled``."""
        ...

    def set_velocity_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s) and angular (rad/s) reference velocity."""
        ...

    def set_acceleration_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s²) and angular (rad/s²) reference acceleration."""
        ...

    def set_jerk_limits(self, linear: float, angular: float) -> None:
        """Peak linear (m/s³) and angular (rad/s³) reference jerk."""
        ...

    def get_pose_reference(self) -> tuple[pin.SE3, np.ndarray]:
        """The current reference pose and twist (in the base link)."""
        ...

    def get_current_pose(self) -> pin.SE3:
        """The task's pose now (in its base link)."""
        ...

    def get_task_state(self) -> str:
        """``reaching`` while a target, waypoints or a velocity command are under way."""
        ...

    def wait_reach(self, timeout: float) -> bool:
        """Block until the task is ``online`` (True) or ``timeout`` seconds pass (False)."""
        ...

    def get_control_mode(self) -> str:
        """The current control mode."""
        ...

    def get_base_link(self) -> str:
        """The frame the task is expressed in."""
        ...


class LinkTaskAPI(MotionTaskAPI, Protocol):
    """A link's pose (Gaze: the position of the reference is the point looked at)."""

    def get_distal_link(self) -> str:
        """The controlled link."""
        ...


class PoseTaskAPI(LinkTaskAPI, Protocol):
    """A link pose in a base link that can change at run time (Cartesian)."""

    def set_base_link(self, base_link: str) -> None:
        """Express the task in ``base_link``; the reference stays still in the world."""
        ...


class PointTaskAPI(MotionTaskAPI, Protocol):
    """A point in the world (the centre of mass)."""

    def set_position_reference(self, position: Sequence[float]) -> None:
        """Go to ``position`` (world), jerk-limited."""
        ...

    def get_position_reference(self) -> np.ndarray:
        """The reference position (world)."""
        ...

    def get_current_position(self) -> np.ndarray:
        """The point now (world)."""
        ...


class PostureTaskAPI(TaskAPI, Protocol):
    """Joint positions by name."""

    def set_reference_posture(self, posture: dict[str, float]) -> None:
        """New reference positions for some joints (the others keep theirs)."""
        ...

    def get_reference_posture(self) -> dict[str, float]:
        """The reference joint positions."""
        ...


class ForceReferenceAPI(TaskAPI, Protocol):
    """A wrench reference next to the task's own (the types whose record sets
    ``force_reference``: ``Interaction``, ``Force``), used by the acceleration controller."""

    def set_force_reference(self, wrench: Sequence[float]) -> None:
        """``[f_x f_y f_z τ_x τ_y τ_z]`` (N, N·m, world axes): for ``Interaction`` the wrench
        the link exerts on what it touches, for ``Force`` the one its contact takes."""
        ...

    def get_force_reference(self) -> np.ndarray:
        """The force reference (world axes)."""
        ...


#: The API a task offers, by the reference its type names.
API_BY_REFERENCE: dict[Reference, type] = {
    Reference.POSE: PoseTaskAPI,
    Reference.GAZE: LinkTaskAPI,
    Reference.POINT: PointTaskAPI,
    Reference.POSTURE: PostureTaskAPI,
    Reference.NONE: TaskAPI,
}
ALL_APIS: tuple[type, ...] = (PoseTaskAPI, PointTaskAPI, PostureTaskAPI, ForceReferenceAPI)
"""Between them, every method of every kind (a proxy for any task offers all of them)."""


def api_methods(api: type) -> dict[str, inspect.Signature]:
    """The methods of a task API protocol (its bases' too), by name, without ``self``."""
    methods: dict[str, inspect.Signature] = {}
    for klass in reversed(api.__mro__):
        if klass is object or klass is Protocol or not getattr(klass, "_is_protocol", False):
            continue
        for name, member in vars(klass).items():
            if not name.startswith("_") and inspect.isfunction(member):
                signature = inspect.signature(member)
                methods[name] = signature.replace(
                    parameters=list(signature.parameters.values())[1:]
                )
    return methods


def is_command(signature: inspect.Signature) -> bool:
    """Whether a method is a command (changes the task: returns ``None``), not a query."""
    return signature.return_annotation in (None, "None")


def all_methods() -> dict[str, inspect.Signature]:
    """Every task API method of every kind, by name."""
    methods: dict[str, inspect.Signature] = {}
    for api in ALL_APIS:
        methods.update(api_methods(api))
    return methods


def commands() -> dict[str, inspect.Signature]:
    """Every task command (of any kind), by name: what the runtime's command table lists."""
    return {name: sig for name, sig in all_methods().items() if is_command(sig)}


def parameters(signature: inspect.Signature) -> list[tuple[str, Any]]:
    """``(name, default)`` of a method's parameters (``inspect.Parameter.empty``: required)."""
    return [(p.name, p.default) for p in signature.parameters.values()]
