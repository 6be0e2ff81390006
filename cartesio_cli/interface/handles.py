"""Task handles: the per-task part of the :class:`CartesianInterface` API.

A handle owns the *reference generation* of its task (online targets, waypoints, velocity
references, the control mode and the base link) and writes the task's reference every tick;
the controller then solves for it. Which handle a task gets is decided by the reference its
type's registry record names; the methods each offers are the task API
(:mod:`~cartesio_cli.interface.task_api`). The handles themselves live in
:mod:`.task_handle` (every task), :mod:`.reference_handles` (poses, gaze targets, points),
:mod:`.posture_handle` and :mod:`.force_handle` (the force API of ``Interaction`` and
``Force``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.force_handle import WITH_FORCE, ImpedanceHandle, WrenchHandle
from cartesio_cli.interface.posture_handle import PosturalHandle
from cartesio_cli.interface.reference_handles import (
    CartesianHandle,
    LinkPoseHandle,
    PointHandle,
    ReferenceHandle,
)
from cartesio_cli.interface.task_handle import (
    CONTROL_MODES,
    DEFAULT_VELOCITY_TTL,
    IN_PROCESS_ONLY,
    LAMBDA_MAX,
    LIMIT_RANGES,
    MAX_WEIGHT,
    ControlMode,
    HandleHost,
    TaskHandle,
    TaskState,
)
from cartesio_cli.stack.registry import Reference
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.references import PROTOCOLS, ForceReferenced

__all__ = [
    "CONTROL_MODES",
    "DEFAULT_VELOCITY_TTL",
    "HANDLES",
    "IN_PROCESS_ONLY",
    "LAMBDA_MAX",
    "LIMIT_RANGES",
    "MAX_WEIGHT",
    "CartesianHandle",
    "ControlMode",
    "HandleHost",
    "ImpedanceHandle",
    "LinkPoseHandle",
    "PointHandle",
    "PosturalHandle",
    "ReferenceHandle",
    "TaskHandle",
    "TaskState",
    "WrenchHandle",
    "make_handle",
]

#: The handle class for each kind of reference.
HANDLES: dict[Reference, Callable[[HandleHost, Any], TaskHandle]] = {
    Reference.POSE: CartesianHandle,
    Reference.GAZE: LinkPoseHandle,
    Reference.POINT: PointHandle,
    Reference.POSTURE: PosturalHandle,
    Reference.NONE: TaskHandle,
}


def make_handle(ci: HandleHost, task: Task) -> TaskHandle:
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
    handle = HANDLES[reference]
    if task.spec.task_type.force_reference:  # the force API next to the reference's
        with_force = WITH_FORCE.get(handle)  # type: ignore[call-overload]
        if with_force is None or not isinstance(task, ForceReferenced):
            raise CartesioError(
                f"a {task.spec.type} task takes a force reference, which a {reference} "
                f"reference's handle cannot offer, or its class {type(task).__name__} does "
                "not implement ForceReferenced",
                task=task.name,
            )
        handle = with_force
    return handle(ci, task)
