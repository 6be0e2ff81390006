"""``acceleration``: the same stack solved for joint accelerations, with joint torques out.

The paper's Math of Tasks is "decoupled from the type of controller"; this one solves the
hierarchy of :class:`~cartesio_cli.controllers.ik.IkController` — same tasks, levels, weights,
bounds and solver — one derivative higher. Each task row ``J v`` becomes the PD law of
CartesI/O's acceleration plugin::

    J q̈ = a_ref + K_d (v_ref − J v) + K_p e − J̇ v,    K_p = lambda / dt²,
                                                      K_d = lambda2 / dt  (2 √K_p by default)

with ``e`` and ``v_ref`` the task's own error and feed-forward velocity (so references,
Ruckig filtering, waypoints and every face work unchanged), ``a_ref`` the change of ``v_ref``
over the last period and ``J̇ v`` the task's drift (Pinocchio's frame and centre-of-mass
accelerations at ``q̈ = 0``). The velocity bounds of ``JointLimits``/``VelocityLimits`` on
the next velocity ``v + q̈ dt`` become bounds on ``q̈``, so joint positions and velocities
stay within their limits exactly as with the velocity IK; ``TorqueLimits`` adds the rows
``|M q̈ + h| <= τ̄``.

Out of each tick: ``q̈``, the joint torques ``τ = M q̈ + h − Σ Jᵀ w`` (:attr:`last_torque`,
RNEA), the contact wrenches ``w`` (:attr:`last_wrenches`) and,
as the solution every face reads, the next velocity ``v + q̈ dt`` — so the control loop's
integration, the kinematic backend, recordings and replay are those of the velocity IK, and
``load_controller`` swaps ``ik`` ↔ ``acceleration`` without a jump (the new controller starts
from the loop's velocity). On MuJoCo the torques drive the joints' motors.

An ``Interaction`` task (Cartesian impedance) takes ``Λ⁻¹ (K e + D (v_ref − J v) + F_ref)``
instead of the PD term, ``Λ⁻¹ = J M⁻¹ Jᵀ``: the link then yields to an external force ``F``
by ``F / K`` and presses what it touches with its force reference
(:mod:`cartesio_cli.tasks.interaction`).

With ``DynamicFeasibility`` the unknown also holds one wrench per contact and the floating
base's equations of motion lead the hierarchy (:mod:`.contact_model`); the QPs see the
wrenches in units of the robot's weight. Contacts are released and made again at run time
(:meth:`AccelerationController.set_contact`). Tasks: Cartesian and Interaction in the world
(or the fixed root link), Com, AngularMomentum, Postural and Force; another type gets an
error naming it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.controllers.contact_model import check_no_contacts, contact_model
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.solver.hqp import HqpResult, LevelProblem
from cartesio_cli.stack.problem import Problem
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.tasks.contacts import ForceTask
from cartesio_cli.tasks.dynamics import TorqueLimitsConstraint
from cartesio_cli.tasks.interaction import InteractionTask
from cartesio_cli.tasks.limits import JointLimitsConstraint
from cartesio_cli.tasks.momentum import AngularMomentumTask
from cartesio_cli.tasks.postural import PosturalTask

__all__ = ["AccelerationController", "BRAKING_TIME"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: After a failed solve the joints decelerate to rest within about this time [s] (as fast as
#: the torque limits allow).
BRAKING_TIME = 0.05


class _AccelerationRows:
    """One task's PD gains, its drift ``J̇ v`` and the feed-forward velocity of last tick."""

    def __init__(self, task: Task, robot: RobotModel, dt: float) -> None:
        self.task = task
        self.dt = dt
        self.previous_ff = task.v_ff.copy()
        self.drift = np.zeros(task.full_size)
        self._frame = -1
        if isinstance(task, CartesianTask):
            if not robot.is_world(task.base_id):
                raise task.spec.error(
                    "the acceleration controller takes Cartesian tasks in the world (or the "
                    "fixed root link) only, for now",
                    "base_link",
                )
            self._frame = task.distal_id
        elif not isinstance(task, ComTask | PosturalTask | AngularMomentumTask):
            raise task.spec.error(
                f"a {task.kind} task is not available at the acceleration level yet "
                "(Cartesian, Com, AngularMomentum and Postural are)",
                "type",
            )

    @property
    def kp(self) -> float:
        """``K_p``: the stack's ``kp``, else ``lambda / dt²`` (``set_lambda`` changes it)."""
        spec = self.task.spec
        return spec.kp if spec.kp is not None else self.task.lambda_ / self.dt**2

    @property
    def kd(self) -> float:
        """``K_d``: the stack's ``kd``, else ``lambda2 / dt``, else critically damped."""
        spec = self.task.spec
        if spec.kd is not None:
            return spec.kd
        return spec.lambda2 / self.dt if spec.lambda2 is not None else 2.0 * math.sqrt(self.kp)

    def write(self, v: np.ndarray, dt: float, mass: np.ndarray | None) -> None:
        """This tick's ``b`` into the task's rows (its ``A`` is the velocity IK's); ``mass``
        is ``M(q)`` (needed by impedance tasks only)."""
        task = self.task
        robot = task.robot
        if self._frame >= 0:
            acc = pin.getFrameClassicalAcceleration(robot.model, robot.data, self._frame, _LWA)
            self.drift[:3] = acc.linear
            self.drift[3:] = acc.angular
        elif isinstance(task, ComTask):
            self.drift[:] = robot.data.acom[0]
        elif isinstance(task, AngularMomentumTask):
            self.drift[:] = task.drift(v)
        feedforward = task.v_ff
        b = (feedforward - self.previous_ff) / dt  # a_ref
        self.previous_ff[:] = feedforward
        if isinstance(task, InteractionTask):  # the spring–damper, through Λ⁻¹ = J M⁻¹ Jᵀ
            assert mass is not None
            wrench = task.stiffness * task.gains * task.e
            wrench += task.damping * (feedforward - task.J @ v)
            wrench += task.force_reference
            b += task.J @ np.linalg.solve(mass, task.J.T @ wrench)
        else:
            b += self.kd * (feedforward - task.J @ v)
            b += self.kp * task.gains * task.e
        b -= self.drift
        task.b[:] = b[task.rows]


class AccelerationController(IkController):
    """Hierarchical control of joint accelerations with torques out (see the module doc).

    The joint velocity is the robot model's (``robot.v``, set by the control loop each tick:
    measured in closed loop, the last command otherwise), so a controller swapped in at run
    time continues from the motion of the one before. With a ``DynamicFeasibility``
    constraint the unknown also holds the contact wrenches (:mod:`.contact_model`).
    """

    name = "acceleration"

    def __init__(self, robot: RobotModel, problem: Problem, dt: float = 0.001) -> None:
        super().__init__(robot, problem, dt)
        stacked = [*self.equalities, *(t for level in self.levels for t in level)]
        tasks = [*stacked, *self.regularizers]
        try:
            if robot.floating_base:
                check_no_contacts(robot, self.inequalities)
            self.contacts = contact_model(robot, self.inequalities, tasks)
        except CartesioError as exc:
            raise exc.located(file=problem.source) from None
        # Velocity-level rows (collision avoidance) act on the next velocity v + q̈ dt; the
        # dynamics' rows are written here, from the model.
        self._velocity_rows = [i for i in self.inequalities if not i.dynamics_level]
        self._torque_limits = next(
            (i for i in self.inequalities if isinstance(i, TorqueLimitsConstraint)), None
        )
        self._rows = [
            _AccelerationRows(t, robot, dt) for t in tasks if not isinstance(t, ForceTask)
        ]
        self._impedance = any(isinstance(r.task, InteractionTask) for r in self._rows)
        self.size = robot.nv if self.contacts is None else self.contacts.size
        if self.contacts is not None:  # the unknowns: q̈ and the wrenches
            self.solver = self._solver(self.size, problem)
        # The solvers' regularisation ε‖x‖² must not pull on a wrench that carries the
        # robot (hundreds of newtons) more than on an acceleration: the QPs see the wrenches
        # in units of the robot's weight (standing, its soles' z rows otherwise missed their
        # zero acceleration by 1.3 mm/s²).
        mass = pin.computeTotalMass(robot.model)
        weight = max(1.0, mass * float(np.linalg.norm(robot.model.gravity.linear)))
        self._unknown_scale = np.ones(self.size)
        self._unknown_scale[robot.nv :] = weight
        self._zero = np.zeros(robot.nv)
        self._identity = np.eye(self.size)[: robot.nv]
        self._ones = np.ones(robot.nv)
        self.last_acceleration = np.zeros(robot.nv)
        self.last_wrenches = np.zeros((0, 6))
        self.last_torque = np.asarray(
            pin.rnea(robot.model, robot.data, robot.q, robot.v, self._zero)
        )

    def _accepts_dynamics_items(self) -> bool:
        return True

    def set_contact(self, link: str, active: bool) -> None:
        """Release a contact of ``DynamicFeasibility`` (a foot about to lift: its wrench is
        zero from the next tick) or make it one again (a foot put down, a hand placed)."""
        if self.contacts is None:
            raise CartesioError("this stack has no contacts (no DynamicFeasibility)")
        self.contacts.set_active(link, active)

    def get_contacts(self) -> dict[str, bool]:
        """Each contact link of ``DynamicFeasibility``: whether it takes a wrench now."""
        return {} if self.contacts is None else dict(self.contacts.active)

    def compute_bounds(self) -> None:
        """The velocity IK's bounds on the next velocity, with the braking distance of every
        joint before its position limit (:meth:`JointLimitsConstraint.apply_braking`)."""
        super().compute_bounds()
        for bound in self.bounds:
            if bound.active and isinstance(bound, JointLimitsConstraint):
                bound.apply_braking(self.lb, self.ub)

    def solve(self) -> HqpResult:
        """Joint accelerations (and contact wrenches) for the current references and state;
        the next velocity."""
        robot, dt, nv = self.robot, self.dt, self.robot.nv
        v = robot.v.copy()
        self.tick += 1
        # The drifts J̇v: joint accelerations at q̈ = 0 (placements are those of q already).
        pin.forwardKinematics(robot.model, robot.data, robot.q, v, self._zero)
        pin.centerOfMass(robot.model, robot.data, robot.q, v, self._zero)
        for buffer in self._buffers:
            buffer.fill(dt, self.tick)
        if self._reg_buffer is not None:
            self._reg_buffer.fill(dt, self.tick)
        dynamics = self.contacts is not None or self._torque_limits is not None
        mass = pin.crba(robot.model, robot.data, robot.q) if dynamics or self._impedance else None
        bias = pin.nonLinearEffects(robot.model, robot.data, robot.q, v) if dynamics else None
        for rows in self._rows:
            if rows.task.active:
                rows.write(v, dt, mass)
        self.compute_bounds()  # bounds on the next velocity v + q̈ dt, as bounds on q̈:
        lb, ub = np.empty(self.size), np.empty(self.size)
        np.divide(self.lb - v, dt, out=lb[:nv])
        np.divide(self.ub - v, dt, out=ub[:nv])
        levels = [self._widen(b) for b in self._buffers]
        regularizer = None if self._reg_buffer is None else self._widen(self._reg_buffer)
        G, h_l, h_u = self._velocity_inequalities(v)
        if self.contacts is not None:
            assert mass is not None and bias is not None
            contacts = self.contacts
            contacts.update()
            contacts.bounds(lb, ub)
            A, b = contacts.dynamics(mass, bias)
            first = LevelProblem(A, b, np.ones(len(b)))
            if self.equalities:  # one leading level of equalities: the dynamics and those
                top = levels.pop(0)
                first = LevelProblem(
                    np.vstack([A, top.A]), np.concatenate([b, top.b]), np.r_[first.w, top.w]
                )
            levels.insert(0, first)
            C, c_l, c_u = contacts.inequalities(mass, bias)
            G, h_l, h_u = np.vstack([G, C]), np.r_[h_l, c_l], np.r_[h_u, c_u]
        elif self._torque_limits is not None:  # the mass and bias of this tick, once
            assert mass is not None and bias is not None
            T, low, high = self._torque_limits.torque_rows(mass, bias, self.size)
            G, h_l, h_u = np.vstack([G, T]), np.r_[h_l, low], np.r_[h_u, high]
        if self.contacts is not None:  # the wrenches in units of the robot's weight
            scale = self._unknown_scale
            levels = [LevelProblem(level.A * scale, level.b, level.w) for level in levels]
            if regularizer is not None:
                regularizer = LevelProblem(regularizer.A * scale, regularizer.b, regularizer.w)
            G = G * scale
            lb /= scale
            ub /= scale
        hard = self.contacts is not None or bool(self.equalities)
        result = self.solver.solve(
            levels, lb, ub, G, h_l, h_u, regularizer=regularizer, hard_first_level=hard
        )
        x = result.x
        if result.status in ("failed", "infeasible"):
            x = self._brake(v, levels[0] if self.contacts is not None else None, G, h_l, h_u)
        if self.contacts is not None:
            x = x * self._unknown_scale
        acceleration = x[:nv]
        self.last_acceleration = acceleration
        if self.contacts is not None:
            self.last_torque = self.contacts.joint_torques(x, v)
            self.last_wrenches = self.contacts.wrenches(x).copy()
        else:
            self.last_torque = np.asarray(pin.rnea(robot.model, robot.data, robot.q, v, x))
        if result.status in ("failed", "infeasible") and self._torque_limits is not None:
            self._torque_limits.saturate(self.last_torque)
        velocity = v + acceleration * dt
        self.last_result = HqpResult(velocity, result.status, result.message, result.level_status)
        return self.last_result

    def _widen(self, buffer: Any) -> LevelProblem:
        """A level over the whole unknown: its joint rows, and its ``Force`` tasks' rows on
        their wrenches."""
        problem = buffer.problem
        if self.contacts is None:
            return problem
        A = np.zeros((len(problem.b), self.size))
        A[:, : self.robot.nv] = problem.A
        b = problem.b.copy()
        for task, rows in zip(buffer.tasks, buffer.slices, strict=True):
            if isinstance(task, ForceTask):
                self.contacts.force_rows(task, A[rows], b[rows])
        return LevelProblem(A, b, problem.w)

    def _velocity_inequalities(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The velocity-level rows ``h_l <= G v⁺ <= h_u`` (collision avoidance) on the next
        velocity ``v⁺ = v + q̈ dt``: ``h_l − G v <= (G dt) q̈ <= h_u − G v``."""
        used = 0
        for item in self._velocity_rows:
            if item.active:
                used += item.fill(
                    self.G[used:], self.h_l[used:], self.h_u[used:], self.dt, self.tick
                )
        G = np.zeros((used, self.size))
        G[:, : self.robot.nv] = self.G[:used] * self.dt
        gv = self.G[:used] @ v
        return G, self.h_l[:used] - gv, self.h_u[:used] - gv

    def _brake(
        self,
        v: np.ndarray,
        dynamics: LevelProblem | None,
        G: np.ndarray,
        h_l: np.ndarray,
        h_u: np.ndarray,
    ) -> np.ndarray:
        """No solution (the bounds ask for more than the torques allow): decelerate towards
        rest in about :data:`BRAKING_TIME`, within the inequality rows (the torque limits,
        the cones) and the equations of motion alone — never a jump."""
        braking = LevelProblem(self._identity, -v / BRAKING_TIME, self._ones)
        free = np.full(self.size, np.inf)
        levels = [braking] if dynamics is None else [dynamics, braking]
        hard = dynamics is not None  # the equations of motion hold; the braking is soft
        result = self.solver.solve(levels, -free, free, G, h_l, h_u, hard_first_level=hard)
        if result.ok:
            return result.x
        fallback = np.zeros(self.size)
        fallback[: self.robot.nv] = -v / BRAKING_TIME
        return fallback
