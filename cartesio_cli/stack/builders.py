"""Python constructors for task specs, to write stacks with the Math of Tasks operators.

Example::

    from cartesio_cli.stack.builders import Cartesian, Postural, JointLimits

    problem = (Cartesian("ee", "panda_hand_tcp") / 0.01 * Postural("posture")) << JointLimits()

Keywords are the stack's YAML keys (``lambda_`` for ``lambda``), validated as in a file.
"""

from __future__ import annotations

from typing import Any

from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import TaskKind
from cartesio_cli.stack.task_parser import build_spec


def Cartesian(label: str, distal_link: str, base_link: str = "world", **kw: Any) -> TaskSpec:  # noqa: N802
    """A 6-D pose task of ``distal_link`` relative to ``base_link``."""
    return build_spec(TaskKind.CARTESIAN, label, distal_link=distal_link, base_link=base_link, **kw)


def Com(label: str = "Com", **kw: Any) -> TaskSpec:  # noqa: N802
    """A centre-of-mass position task (world frame)."""
    return build_spec(TaskKind.COM, label, **kw)


def Postural(label: str = "Postural", **kw: Any) -> TaskSpec:  # noqa: N802
    """A joint-space posture task."""
    return build_spec(TaskKind.POSTURAL, label, **kw)


def Gaze(label: str, distal_link: str, base_link: str = "world", **kw: Any) -> TaskSpec:  # noqa: N802
    """Point the x axis of ``distal_link`` at a target point (2-D task)."""
    return build_spec(TaskKind.GAZE, label, distal_link=distal_link, base_link=base_link, **kw)


def JointLimits(label: str = "JointLimits", **kw: Any) -> TaskSpec:  # noqa: N802
    """Joint position limits as velocity bounds."""
    return build_spec(TaskKind.JOINT_LIMITS, label, **kw)


def VelocityLimits(label: str = "VelocityLimits", **kw: Any) -> TaskSpec:  # noqa: N802
    """Joint velocity limits as bounds."""
    return build_spec(TaskKind.VELOCITY_LIMITS, label, **kw)
