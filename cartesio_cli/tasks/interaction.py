"""Cartesian impedance (CartesI/O's ``Interaction``): a link held by a spring and a damper."""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, TaskKind
from cartesio_cli.tasks.base import builtin_type
from cartesio_cli.tasks.cartesian import TASK_TYPE as CARTESIAN_TYPE
from cartesio_cli.tasks.cartesian import CartesianTask

#: Default stiffness [N/m ×3, N·m/rad ×3] and damping [N·s/m ×3, N·m·s/rad ×3].
STIFFNESS = (500.0, 500.0, 500.0, 50.0, 50.0, 50.0)
DAMPING = (50.0, 50.0, 50.0, 5.0, 5.0, 5.0)
MAX_GAIN = 1e6


def _six(value: Any, key: str) -> list[float]:
    """A scalar (every axis) or six numbers, each in [0, 1e6]."""
    items = [value] * 6 if rules.is_real(value) else value
    vector = rules.vector(items, key, 6, MAX_GAIN)
    if np.any(vector < 0.0):
        raise CartesioError(f"{key} must be >= 0 on every axis, got {vector.tolist()}")
    return [float(x) for x in vector]


class InteractionTask(CartesianTask):
    r"""A Cartesian pose task that behaves as a spring–damper on the link (impedance).

    On the ``acceleration`` controller its rows are CartesI/O's Interaction law::

        J q̈ = a_ref + Λ⁻¹ (K e + D (v_ref − J v) + F_ref) − J̇ v,     Λ⁻¹ = J M⁻¹ Jᵀ

    with ``K`` = ``stiffness`` and ``D`` = ``damping`` (diagonal, per axis of the base link:
    linear x y z, angular x y z), ``e`` the Cartesian task's error and ``F_ref`` the force
    reference (``set_force_reference``: the wrench the link exerts on what it touches). The
    torques it yields, ``Jᵀ (K e + D ė + F_ref)`` on top of the dynamics, make the link yield
    to an external force ``F`` by ``(F + F_ref) / K`` at rest, and press a surface its
    reference lies on with ``F_ref``. On the velocity IK it is a Cartesian task (``lambda``)
    and the force reference waits for the acceleration controller.
    """

    kind = TaskKind.INTERACTION

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.stiffness = np.array(spec.params["stiffness"])
        self.damping = np.array(spec.params["damping"])
        self.force_reference = np.zeros(6)


TASK_TYPE = builtin_type(
    InteractionTask,
    CARTESIAN_TYPE.reference,
    keys={
        **CARTESIAN_TYPE.keys,
        "stiffness": Key(_six, list(STIFFNESS), "spring per axis [N/m, N·m/rad] (or one number)"),
        "damping": Key(_six, list(DAMPING), "damper per axis [N·s/m, N·m·s/rad] (or one number)"),
    },
    summary="Cartesian impedance: a link held by a spring and a damper (acceleration controller)",
    check=CARTESIAN_TYPE.check,
    force_reference=True,
)
