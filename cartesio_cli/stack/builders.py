"""Python constructors for task specs, to write stacks with the Math of Tasks operators.

Example::

    from cartesio_cli.stack.builders import Cartesian, Postural, JointLimits

    problem = (Cartesian("ee", "panda_hand_tcp") / 0.01 * Postural("posture")) << JointLimits()

Keywords are the stack's YAML keys (``lambda_`` for ``lambda``), validated as in a file.
"""

from __future__ import annotations

from typing import Any, Protocol

from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import TaskKind
from cartesio_cli.stack.task_parser import build_spec


class LabelledBuilder(Protocol):
    """A builder whose only argument is the label (by default the type's name)."""

    def __call__(self, label: str = ..., **kw: Any) -> TaskSpec:
        """The spec labelled ``label``, with the stack's YAML keys ``kw``."""
        ...


def _labelled(kind: TaskKind, doc: str) -> LabelledBuilder:
    """The builder of a ``kind`` task taking only a label, defaulting to the type's name."""

    def build(label: str = kind.value, **kw: Any) -> TaskSpec:
        return build_spec(kind, label, **kw)

    build.__name__ = build.__qualname__ = kind.value
    build.__doc__ = doc
    return build


def Cartesian(label: str, distal_link: str, base_link: str = "world", **kw: Any) -> TaskSpec:  # noqa: N802
    """A 6-D pose task of ``distal_link`` relative to ``base_link``."""
    return build_spec(TaskKind.CARTESIAN, label, distal_link=distal_link, base_link=base_link, **kw)


def Gaze(label: str, distal_link: str, base_link: str = "world", **kw: Any) -> TaskSpec:  # noqa: N802
    """Point the x axis of ``distal_link`` at a target point (2-D task)."""
    return build_spec(TaskKind.GAZE, label, distal_link=distal_link, base_link=base_link, **kw)


Com = _labelled(TaskKind.COM, "A centre-of-mass position task (world frame).")
Postural = _labelled(TaskKind.POSTURAL, "A joint-space posture task.")
JointLimits = _labelled(TaskKind.JOINT_LIMITS, "Joint position limits as velocity bounds.")
VelocityLimits = _labelled(TaskKind.VELOCITY_LIMITS, "Joint velocity limits as bounds.")
