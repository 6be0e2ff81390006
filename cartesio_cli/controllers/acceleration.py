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

Out of each tick: ``q̈``, the joint torques ``τ = M q̈ + h`` (:attr:`last_torque`, RNEA) and,
as the solution every face reads, the next velocity ``v + q̈ dt`` — so the control loop's
integration, the kinematic backend, recordings and replay are those of the velocity IK, and
``load_controller`` swaps ``ik`` ↔ ``acceleration`` without a jump (the new controller starts
from the loop's velocity). On MuJoCo the torques drive the joints' motors.

An ``Interaction`` task (Cartesian impedance) takes ``Λ⁻¹ (K e + D (v_ref − J v))`` instead
of the PD term, ``Λ⁻¹ = J M⁻¹ Jᵀ``: the link then yields to an external force ``F`` by
``F / K`` (:mod:`cartesio_cli.tasks.interaction`).

This release covers fixed-base robots without contacts: Cartesian and Interaction tasks in the
world (or the fixed root link), Com and Postural tasks. Contact wrenches (``Force``,
``FrictionCone``, ``DynamicFeasibility``) are the next step; a stack that needs them gets an
error naming it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.solver.hqp import HqpResult, LevelProblem
from cartesio_cli.stack.problem import Problem
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.tasks.interaction import InteractionTask
from cartesio_cli.tasks.limits import JointLimitsConstraint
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
        spec = task.spec
        self.kp = task.lambda_ / dt**2
        self.kd = spec.lambda2 / dt if spec.lambda2 is not None else 2.0 * math.sqrt(self.kp)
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
        elif not isinstance(task, ComTask | PosturalTask):
            raise task.spec.error(
                f"a {task.kind} task is not available at the acceleration level yet "
                "(Cartesian, Com and Postural are)",
                "type",
            )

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
        feedforward = task.v_ff
        b = (feedforward - self.previous_ff) / dt  # a_ref
        self.previous_ff[:] = feedforward
        if isinstance(task, InteractionTask):  # the spring–damper, through Λ⁻¹ = J M⁻¹ Jᵀ
            assert mass is not None
            wrench = task.stiffness * task.gains * task.e
            wrench += task.damping * (feedforward - task.J @ v)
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
    time continues from the motion of the one before.
    """

    name = "acceleration"

    def __init__(self, robot: RobotModel, problem: Problem, dt: float = 0.001) -> None:
        if robot.floating_base:
            raise CartesioError(
                "the acceleration controller needs contact forces for a floating-base robot, "
                "which it does not model yet: use a fixed-base robot (the ik controller "
                "serves floating-base robots)",
                file=problem.source,
            )
        super().__init__(robot, problem, dt)
        self._rows = [
            _AccelerationRows(task, robot, dt)
            for tasks in (self.equalities, *self.levels, self.regularizers)
            for task in tasks
        ]
        self._impedance = any(isinstance(r.task, InteractionTask) for r in self._rows)
        self._zero = np.zeros(robot.nv)
        self._identity, self._ones = np.eye(robot.nv), np.ones(robot.nv)
        self.last_acceleration = np.zeros(robot.nv)
        self.last_torque = np.asarray(
            pin.rnea(robot.model, robot.data, robot.q, robot.v, self._zero)
        )

    def _accepts_dynamics_items(self) -> bool:
        return True

    def compute_bounds(self) -> None:
        """The velocity IK's bounds on the next velocity, with the braking distance of every
        joint before its position limit (:meth:`JointLimitsConstraint.apply_braking`)."""
        super().compute_bounds()
        for bound in self.bounds:
            if bound.active and isinstance(bound, JointLimitsConstraint):
                bound.apply_braking(self.lb, self.ub)

    def _brake(
        self,
        v: np.ndarray,
        G: np.ndarray | None,
        h_l: np.ndarray | None,
        h_u: np.ndarray | None,
    ) -> np.ndarray:
        """No solution (the bounds ask for more than the torques allow): decelerate towards
        rest in about :data:`BRAKING_TIME`, within the inequality rows (the torque limits)
        alone — never a jump, never a torque beyond its limit."""
        braking = LevelProblem(self._identity, -v / BRAKING_TIME, self._ones)
        free = np.full(self.robot.nv, np.inf)
        result = self.solver.solve([braking], -free, free, G, h_l, h_u)
        return result.x if result.ok else -v / BRAKING_TIME

    def solve(self) -> HqpResult:
        """Joint accelerations for the current references and state; the next velocity."""
        robot, dt = self.robot, self.dt
        v = robot.v.copy()
        self.tick += 1
        tick = self.tick
        # The drifts J̇v: joint accelerations at q̈ = 0 (placements are those of q already).
        pin.forwardKinematics(robot.model, robot.data, robot.q, v, self._zero)
        pin.centerOfMass(robot.model, robot.data, robot.q, v, self._zero)
        for buffer in self._buffers:
            buffer.fill(dt, tick)
        if self._reg_buffer is not None:
            self._reg_buffer.fill(dt, tick)
        mass = pin.crba(robot.model, robot.data, robot.q) if self._impedance else None
        for rows in self._rows:
            if rows.task.active:
                rows.write(v, dt, mass)
        self.compute_bounds()  # bounds on the next velocity v + q̈ dt ...
        self.lb -= v  # ... as bounds on q̈
        self.lb /= dt
        self.ub -= v
        self.ub /= dt
        G = h_l = h_u = None
        if self.inequalities and self.compute_inequalities():
            used = self.inequality_rows
            G, h_l, h_u = self.G[:used], self.h_l[:used], self.h_u[:used]
        result = self.solver.solve(
            [b.problem for b in self._buffers],
            self.lb,
            self.ub,
            G,
            h_l,
            h_u,
            regularizer=None if self._reg_buffer is None else self._reg_buffer.problem,
            hard_first_level=bool(self.equalities),
        )
        acceleration = result.x
        if result.status in ("failed", "infeasible"):
            acceleration = self._brake(v, G, h_l, h_u)
        self.last_acceleration = acceleration
        self.last_torque = np.asarray(pin.rnea(robot.model, robot.data, robot.q, v, acceleration))
        result = HqpResult(
            v + acceleration * dt, result.status, result.message, result.level_status
        )
        self.last_result = result
        return result
