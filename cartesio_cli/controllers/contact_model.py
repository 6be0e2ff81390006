"""The contacts of the ``acceleration`` controller: the wrench unknowns and their rows.

The unknown is ``x = [q̈; w_1; …; w_C]``: the joint accelerations, then one wrench (6, world
axes, at the link's origin) per contact link of the stack's ``DynamicFeasibility``. This
module writes what the contact types of :mod:`cartesio_cli.tasks.contacts` add to each tick's
problem: the floating base's equations of motion (an equality above every level), the cone,
centre-of-pressure, twist and torque rows, the wrench bounds, the ``Force`` tasks' columns, and the
joint torques of a solution.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.tasks.base import InequalityConstraint, Task
from cartesio_cli.tasks.contacts import (
    WRENCH,
    ContactItem,
    CopConstraint,
    DynamicFeasibilityConstraint,
    ForceLimitsConstraint,
    ForceTask,
    FrictionConeConstraint,
    NormalTorqueConstraint,
    SoleItem,
)
from cartesio_cli.tasks.dynamics import TorqueLimitsConstraint

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
BASE = 6  # the floating base's velocity rows


class ContactModel:
    """The contact links of ``feasibility`` and the items acting on their wrenches."""

    def __init__(
        self,
        robot: RobotModel,
        feasibility: DynamicFeasibilityConstraint,
        items: list[InequalityConstraint],
        tasks: list[Task],
    ) -> None:
        self.robot = robot
        self.links = feasibility.contacts
        self.points = feasibility.points
        self.frames = feasibility.frames
        self.nv = robot.nv
        self.size = robot.nv + WRENCH * len(self.links)
        self.cones = [i for i in items if isinstance(i, FrictionConeConstraint)]
        self.cops = [i for i in items if isinstance(i, CopConstraint)]
        self.twists = [i for i in items if isinstance(i, NormalTorqueConstraint)]
        self.limits = [i for i in items if isinstance(i, ForceLimitsConstraint)]
        self.torque = next((i for i in items if isinstance(i, TorqueLimitsConstraint)), None)
        self.forces = [t for t in tasks if isinstance(t, ForceTask)]
        linked: list[ContactItem] = [
            *self.cones,
            *self.cops,
            *self.twists,
            *self.limits,
            *self.forces,
        ]
        for item in linked:
            if item.link not in self.links:
                raise item.spec.error(self._not_a_contact(item.link), "link")
        if self.torque is not None:
            named = self.torque.spec.params["contacts"]
            if named and set(named) != set(self.links):
                raise self.torque.spec.error(
                    f"contacts {named} differ from DynamicFeasibility's {self.links}",
                    "contacts",
                )
        self.jacobians = np.zeros((len(self.links), WRENCH, robot.nv))
        self.active = dict.fromkeys(self.links, True)  # released contacts take no wrench

    def set_active(self, link: str, active: bool) -> None:
        """Make ``link`` a contact again, or release it (its wrench is zero from the next
        tick: move the load off it first, the foot or hand is then free to move)."""
        if link not in self.active:
            raise CartesioError(
                self._not_a_contact(link), suggestions=close_matches(link, self.links)
            )
        self.active[link] = bool(active)

    def _not_a_contact(self, link: str) -> str:
        return (
            f"'{link}' is not a contact of DynamicFeasibility (contacts: {', '.join(self.links)})"
        )

    def column(self, link: str) -> int:
        """Where the wrench of ``link`` starts in ``x``."""
        return self.nv + WRENCH * self.links.index(link)

    def update(self) -> None:
        """The contact Jacobians at the model's current state (world-aligned)."""
        robot = self.robot
        for k, frame in enumerate(self.frames):
            self.jacobians[k] = pin.getFrameJacobian(robot.model, robot.data, frame, _LWA)

    def dynamics(self, mass: np.ndarray, bias: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``A x = b``: ``M_b q̈ − Σ J_kbᵀ w_k = −h_b`` (the unactuated rows)."""
        A = np.zeros((BASE, self.size))
        A[:, : self.nv] = mass[:BASE]
        for k in range(len(self.links)):
            start = self.nv + WRENCH * k
            A[:, start : start + WRENCH] = -self.jacobians[k][:, :BASE].T
        return A, -bias[:BASE]

    def inequalities(
        self, mass: np.ndarray, bias: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cone, CoP, twist and torque rows ``h_l <= G x <= h_u`` of this tick."""
        rows: list[np.ndarray] = []
        lower: list[np.ndarray] = []
        upper: list[np.ndarray] = []
        oMf = self.robot.data.oMf
        for cone in self.cones:
            C = np.zeros((cone.ROWS, self.size))
            start = self.column(cone.link)
            C[:, start : start + 3] = cone.rows(oMf[cone.frame].rotation)
            rows.append(C)
        sole_items: list[SoleItem] = [*self.cops, *self.twists]
        for item in sole_items:
            C = np.zeros((item.ROWS, self.size))
            start = self.column(item.link)
            C[:, start : start + WRENCH] = item.rows(oMf[item.frame].rotation)
            rows.append(C)
        count = sum(len(r) for r in rows)
        lower.append(np.full(count, -np.inf))
        upper.append(np.zeros(count))
        if self.torque is not None:
            T, low, high = self.torque.torque_rows(mass, bias, self.size, self.jacobians)
            rows.append(T)
            lower.append(low)
            upper.append(high)
        if not rows:
            return np.zeros((0, self.size)), np.zeros(0), np.zeros(0)
        return np.vstack(rows), np.concatenate(lower), np.concatenate(upper)

    def bounds(self, lb: np.ndarray, ub: np.ndarray) -> None:
        """The wrench bounds (``ForceLimits``; no moment at a point contact; zero for a
        released contact) into ``lb``/``ub`` (size of ``x``)."""
        lb[self.nv :] = -np.inf
        ub[self.nv :] = np.inf
        for limit in self.limits:
            start = self.column(limit.link)
            lb[start : start + WRENCH] = np.maximum(lb[start : start + WRENCH], limit.low)
            ub[start : start + WRENCH] = np.minimum(ub[start : start + WRENCH], limit.high)
        for link in self.points:  # a force at the link's origin, no moment
            start = self.column(link) + 3
            lb[start : start + 3] = ub[start : start + 3] = 0.0
        for link, active in self.active.items():
            if not active:
                start = self.column(link)
                lb[start : start + WRENCH] = ub[start : start + WRENCH] = 0.0

    def force_rows(self, task: ForceTask, A: np.ndarray, b: np.ndarray) -> None:
        """A ``Force`` task's rows ``w = w_ref`` into its slice of a level (``A``: the
        level's rows of this task over ``x``)."""
        start = self.column(task.link)
        A[:, start : start + WRENCH] = np.eye(WRENCH)[task.rows]
        b[:] = task.force_reference[task.rows]

    def wrenches(self, x: np.ndarray) -> np.ndarray:
        """The contact wrenches of a solution, one row per contact."""
        return x[self.nv :].reshape(len(self.links), WRENCH)

    def joint_torques(self, x: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``τ = M q̈ + h − Σ J_kᵀ w_k`` (RNEA), every velocity row (the base's are ~0)."""
        robot = self.robot
        tau = np.asarray(pin.rnea(robot.model, robot.data, robot.q, velocity, x[: self.nv]))
        for k, wrench in enumerate(self.wrenches(x)):
            tau = tau - self.jacobians[k].T @ wrench
        for task in self.forces:
            start = self.column(task.link)
            task.wrench[:] = x[start : start + WRENCH]
        return tau


def contact_model(
    robot: RobotModel, items: list[InequalityConstraint], tasks: list[Task]
) -> ContactModel | None:
    """The contacts of a stack (None without ``DynamicFeasibility``), or an error naming what
    needs one."""
    feasibility = [i for i in items if isinstance(i, DynamicFeasibilityConstraint)]
    if len(feasibility) > 1:
        raise feasibility[1].spec.error("only one DynamicFeasibility per stack", "type")
    if not feasibility:
        needy = [
            i
            for i in [*items, *tasks]
            if isinstance(
                i,
                FrictionConeConstraint
                | CopConstraint
                | NormalTorqueConstraint
                | ForceLimitsConstraint
                | ForceTask,
            )
        ]
        if needy:
            raise needy[0].spec.error(
                f"a {needy[0].kind} needs the contacts of a DynamicFeasibility constraint",
                "type",
            )
        return None
    return ContactModel(robot, feasibility[0], items, tasks)


def check_no_contacts(robot: RobotModel, items: list[InequalityConstraint]) -> None:
    """A floating-base robot needs contacts to be controlled at the acceleration level."""
    if robot.floating_base and not any(isinstance(i, DynamicFeasibilityConstraint) for i in items):
        raise CartesioError(
            "a floating-base robot at the acceleration level needs its contacts: add a "
            "DynamicFeasibility constraint (contacts: [links]) with their friction cones"
        )
