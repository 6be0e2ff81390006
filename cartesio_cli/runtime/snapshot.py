"""State snapshots: what the control loop publishes for the non-real-time side.

A :class:`Snapshot` is immutable and built once per published tick, so readers in other
threads (ROS publishers, the recorder, the REPL, the web page) never touch live objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from cartesio_cli.interface.force_handle import ForceReferenceMixin
from cartesio_cli.interface.handles import LinkPoseHandle, PosturalHandle, ReferenceHandle
from cartesio_cli.stack.registry import Reference, reference_of

if TYPE_CHECKING:
    from cartesio_cli.runtime.loop import ControlLoop


@dataclass(frozen=True)
class TaskSnapshot:
    """One task at one tick. Poses are in the task's base link (world for Com)."""

    name: str
    kind: str
    active: bool
    lambda_: float
    weight: np.ndarray
    error: np.ndarray
    base_link: str = "world"
    distal_link: str = ""
    control_mode: str = "position"
    state: str = "online"
    pose: pin.SE3 | None = None
    reference: pin.SE3 | None = None
    velocity_reference: np.ndarray | None = None
    posture_reference: dict[str, float] | None = None
    force_reference: np.ndarray | None = None  # Interaction, Force: [f; τ], world axes

    @property
    def reference_kind(self) -> Reference:
        """What reference the task takes (from its type's registry record)."""
        return reference_of(self.kind)


@dataclass(frozen=True)
class Snapshot:
    """Robot, tasks and timing at one tick."""

    tick: int
    time: float
    controller: str
    q: np.ndarray
    v: np.ndarray
    joint_names: list[str]
    com: np.ndarray
    tasks: dict[str, TaskSnapshot]
    solver_status: str
    compute_time: float
    frames: dict[str, pin.SE3] = field(default_factory=dict)
    started: float | None = None  # perf_counter() at the tick's start (real-time runs)


def take_snapshot(
    loop: ControlLoop,
    compute_time: float,
    frames: tuple[str, ...] = (),
    started: float | None = None,
) -> Snapshot:
    """A snapshot of the loop's current state (after a tick that began at ``started``)."""
    ci = loop.controller
    robot = loop.robot
    tasks: dict[str, TaskSnapshot] = {}
    for name in ci.get_task_list():
        handle = ci.get_task(name)
        task = handle.task
        common = dict(
            name=name,
            kind=handle.kind,
            active=task.active,
            lambda_=task.lambda_,
            weight=task.weights.copy(),
            error=task.e[task.rows].copy(),
            force_reference=(
                handle.get_force_reference() if isinstance(handle, ForceReferenceMixin) else None
            ),
        )
        if isinstance(handle, ReferenceHandle):
            reference, twist = handle.get_pose_reference()
            tasks[name] = TaskSnapshot(
                **common,
                base_link=handle.get_base_link(),
                distal_link=handle.get_distal_link() if isinstance(handle, LinkPoseHandle) else "",
                control_mode=handle.get_control_mode().value,
                state=handle.get_task_state().value,
                pose=handle.get_current_pose(),
                reference=reference,
                velocity_reference=twist,
            )
        elif isinstance(handle, PosturalHandle):
            tasks[name] = TaskSnapshot(
                **common,
                posture_reference=handle.get_reference_posture(),
            )
        else:
            tasks[name] = TaskSnapshot(**common)
    return Snapshot(
        tick=loop.ticks,
        time=loop.time,
        controller=ci.name,
        q=loop.q.copy(),
        v=loop.v.copy(),
        joint_names=list(robot.joint_names),
        com=robot.com(),
        tasks=tasks,
        solver_status=ci.last_result.status,
        compute_time=compute_time,
        frames={f: robot.frame_pose(f) for f in frames},
        started=started,
    )


def task_frames(loop: Any) -> tuple[str, ...]:
    """Distal links of the loop's Cartesian and Gaze tasks (the frames clients ask about)."""
    frames: dict[str, None] = {}
    for name in loop.controller.get_task_list():
        handle = loop.controller.get_task(name)
        getter = getattr(handle, "get_distal_link", None)
        if getter is not None:
            frames.setdefault(str(getter()), None)
    return tuple(frames)
