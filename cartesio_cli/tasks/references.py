"""What a task class offers the CartesianInterface, per kind of reference.

A task type's registry record names its :class:`~cartesio_cli.stack.registry.Reference`; the
interface then drives the task through the matching protocol below (its handle writes
``reference`` and ``velocity_reference`` every tick and reads the current value back). A new
task type gets pose, point or posture references, their ROS 2 topics, the REPL variable and the
web marker by implementing one of these, nothing more.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from cartesio_cli.stack.registry import Reference


@runtime_checkable
class PoseReferenced(Protocol):
    """A link pose in ``base_link`` (Cartesian; Gaze, whose reference's position is looked at)."""

    base_link: str
    distal_link: str
    reference: pin.SE3
    velocity_reference: np.ndarray  # (6,) twist [v, ω] in the base frame

    def current_pose(self) -> pin.SE3:
        """The distal link's pose in the base frame now."""
        ...

    def reset_reference(self) -> None:
        """Hold still where the task is now."""
        ...


@runtime_checkable
class BaseLinkMovable(PoseReferenced, Protocol):
    """A pose task that can be re-expressed in another base link (``set_base_link``)."""

    def set_base(self, base_link: str) -> None:
        """Express the task in ``base_link``, keeping the reference still in the world."""
        ...


@runtime_checkable
class PointReferenced(Protocol):
    """A point in the world (the centre of mass, or any point a task places)."""

    reference: np.ndarray  # (3,) world position
    velocity_reference: np.ndarray  # (3,) world velocity

    def current_position(self) -> np.ndarray:
        """The point now (world)."""
        ...

    def reset_reference(self) -> None:
        """Hold still where the point is now."""
        ...


@runtime_checkable
class PostureReferenced(Protocol):
    """Joint positions (a configuration vector, size nq)."""

    reference: np.ndarray

    def reset_reference(self) -> None:
        """Hold the current posture."""
        ...


@runtime_checkable
class ForceReferenced(Protocol):
    """A wrench reference ``[f; τ]`` (6, world axes) next to the task's reference kind: the
    wrench an ``Interaction`` link exerts on what it touches, or the one a ``Force`` task's
    contact takes (types whose record sets ``force_reference``)."""

    force_reference: np.ndarray


#: The protocol a task class must implement for each reference kind.
PROTOCOLS: dict[Reference, type] = {
    Reference.POSE: BaseLinkMovable,
    Reference.GAZE: PoseReferenced,
    Reference.POINT: PointReferenced,
    Reference.POSTURE: PostureReferenced,
}
