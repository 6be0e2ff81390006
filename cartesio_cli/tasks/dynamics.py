"""Dynamics-level constraints: rows on the joint accelerations ``q̈`` that come from the
equations of motion (taken by the ``acceleration`` controller only)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import InequalityConstraint, builtin_type, floating_base_mask


class TorqueLimitsConstraint(InequalityConstraint):
    r"""Joint torques within the URDF effort limits (CartesI/O's ``TorqueLimits``).

    With the equations of motion of a robot without contacts, ``τ = M(q) q̈ + h(q, v)``
    (``h``: Coriolis, centrifugal and gravity terms, Pinocchio's ``nonLinearEffects``), each
    actuated joint ``i`` with an effort limit ``τ̄_i`` adds the row::

        −τ̄_i − h_i  <=  M_i q̈  <=  τ̄_i − h_i

    With contacts, ``τ = M q̈ + h − Σ J_kᵀ w_k`` and the rows take the wrenches too
    (:mod:`cartesio_cli.controllers.contact_model`). A joint whose URDF gives no effort limit
    (0 or infinite) adds no row; the floating base's six rows have none.
    """

    kind = TaskKind.TORQUE_LIMITS
    dynamics_level = True

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        effort = np.asarray(robot.model.effortLimit, dtype=float)
        actuated = ~floating_base_mask(robot) if robot.floating_base else np.ones(robot.nv, bool)
        limited = actuated & np.isfinite(effort) & (effort > 0.0)
        self.rows = np.flatnonzero(limited)
        self.effort = effort[self.rows]
        self.max_rows = int(self.rows.size)
        if self.max_rows == 0:
            raise CartesioError(
                "TorqueLimits: the robot's URDF gives no joint an effort limit",
                file=spec.file,
                task=spec.label,
            )

    def fill(self, G: np.ndarray, h_l: np.ndarray, h_u: np.ndarray, dt: float, tick: int) -> int:
        robot = self.robot
        mass = pin.crba(robot.model, robot.data, robot.q)
        bias = pin.nonLinearEffects(robot.model, robot.data, robot.q, robot.v)
        rows, low, high = self.torque_rows(mass, bias, G.shape[1])
        n = self.max_rows
        G[:n], h_l[:n], h_u[:n] = rows, low, high
        return n

    def torque_rows(
        self,
        mass: np.ndarray,
        bias: np.ndarray,
        size: int,
        contact_jacobians: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows over an unknown of ``size`` (``q̈``, then 6 per contact wrench, whose
        world-aligned Jacobians are ``contact_jacobians``) for ``M(q)`` and ``h(q, v)``."""
        limited, nv = self.rows, mass.shape[0]
        G = np.zeros((limited.size, size))
        G[:, :nv] = mass[limited]  # Pinocchio 4 returns the whole symmetric matrix
        for k, jacobian in enumerate(() if contact_jacobians is None else contact_jacobians):
            G[:, nv + 6 * k : nv + 6 * k + 6] = -jacobian[:, limited].T
        return G, -self.effort - bias[limited], self.effort - bias[limited]

    def saturate(self, torque: np.ndarray) -> None:
        """Clip ``torque`` (size nv, in place) to the efforts: what a fallback without a
        solution sends, since its rows did not hold."""
        torque[self.rows] = np.clip(torque[self.rows], -self.effort, self.effort)


def _contacts(value: Any, key: str) -> list[str]:
    items = rules.sequence(value, key, 0, 16)
    return [rules.name(item, f"{key}[{i}]") for i, item in enumerate(items)]


TORQUE_LIMITS_TYPE = builtin_type(
    TorqueLimitsConstraint,
    Reference.NONE,
    keys={
        "contacts": Key(
            _contacts, [], "CartesI/O's: the contact links (their wrenches always enter here)"
        )
    },
    summary="joint torques within the URDF effort limits (acceleration controller)",
)
