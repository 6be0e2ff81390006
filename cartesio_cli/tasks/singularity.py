r"""Slowing a task down near a singularity of its Jacobian, as MoveIt Servo does.

A task's rows ``A v ≈ b`` lose rank at a singularity: the closer the Jacobian ``J`` (the
task's selected rows, restricted to the actuated joints of its chain) is to losing rank, the
larger the joint velocities a task velocity asks for. The distance is measured by the
**condition number** of its singular value decomposition ``J = U Σ Vᵀ``
(``σ₁ ≥ … ≥ σ_r``, ``r = min(rows, joints)``)::

    κ = σ₁ / σ_r          (1 for a perfectly conditioned task, ∞ at a singularity)

The left singular vector ``u_r`` of ``σ_r`` is the task direction the Jacobian is losing. Its
sign is arbitrary (the SVD gives ``±(u_r, v_r)``); the sign that points *toward* the
singularity is the one along which ``κ`` grows when the joints move by ``J⁺ u_r = v_r / σ_r``.
MoveIt Servo finds it by stepping the joints and recomputing ``κ``; here the first-order rate
is used instead. For simple singular values ``dσ_i = u_iᵀ dJ v_i``, so for a joint motion
``δq`` with ``dJ = ∂J/∂q · δq``::

    dκ = κ (u₁ᵀ dJ v₁ / σ₁ − u_rᵀ dJ v_r / σ_r)

and ``sign(dκ) = sign(g)`` with the form that stays finite at ``σ_r = 0`` (multiplied by
``σ_r / κ > 0``)::

    g = (σ_r / σ₁) u₁ᵀ dJ v₁ − u_rᵀ dJ v_r

(:func:`condition_number_rate`, :func:`toward_singularity`). ``dJ`` along ``δq = v_r`` is a
forward difference of the task's Jacobian over a step of ``1e-6`` rad, computed on a
separate Pinocchio ``Data`` (the robot's own state is never touched).

The **rule** (MoveIt Servo's ``lower_singularity_threshold`` and
``hard_stop_singularity_threshold``, ``κ_l < κ_h``): when the task's commanded velocity ``b``
has a component toward the singularity (``u · b > 0`` with ``u`` the signed ``u_r``), the
whole of ``b`` is scaled by::

    s = 1                              κ ≤ κ_l
    s = (κ_h − κ) / (κ_h − κ_l)        κ_l < κ < κ_h
    s = 0                              κ ≥ κ_h

(:func:`singularity_scale`). Motion away from the singularity (``u · b ≤ 0``) is never scaled,
so the task can always be driven back out; MoveIt also slows that motion down (by its
``leaving_singularity_threshold_multiplier``), this rule does not.

``κ`` mixes metres and radians when the task has both linear and angular rows (as in MoveIt);
a task of linear rows only (``indices: [0, 1, 2]``) measures the position singularity alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from cartesio_cli import validation as rules
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key
from cartesio_cli.tasks.base import floating_base_mask

if TYPE_CHECKING:
    from cartesio_cli.tasks.link import LinkTask

#: Joint step of the forward difference giving ``dJ`` (rad or m): small enough that the
#: truncation error is negligible, large enough that rounding (``ε / h``) is too.
DIRECTION_STEP = 1e-6

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.ReferenceFrame.WORLD

JacobianAt = Callable[[np.ndarray], np.ndarray]
"""``jacobian_at(q)``: the task's full Jacobian (every row, every velocity) at ``q``."""


# --------------------------------------------------------------------------- the maths


def condition_number(singular_values: np.ndarray) -> float:
    """``κ = σ₁ / σ_r`` of singular values in decreasing order; ``inf`` when ``σ_r = 0``."""
    smallest = float(singular_values[-1])
    largest = float(singular_values[0])
    return largest / smallest if smallest > 0.0 else math.inf


def condition_number_rate(
    U: np.ndarray, sigma: np.ndarray, Vt: np.ndarray, dJ: np.ndarray
) -> float:
    """First-order change ``dκ = κ (u₁ᵀ dJ v₁ / σ₁ − u_rᵀ dJ v_r / σ_r)`` of the condition
    number of ``J = U diag(σ) Vᵀ`` (thin SVD) when ``J`` changes by ``dJ``.

    Exact to first order when ``σ₁`` and ``σ_r`` are simple singular values and ``σ_r > 0``.
    """
    kappa = condition_number(sigma)
    first = U[:, 0].dot(dJ.dot(Vt[0])) / sigma[0]
    last = U[:, -1].dot(dJ.dot(Vt[-1])) / sigma[-1]
    return float(kappa * (first - last))


def toward_singularity(U: np.ndarray, sigma: np.ndarray, Vt: np.ndarray, dJ: np.ndarray) -> int:
    """``+1`` if moving the task along ``u_r`` (the joints along ``v_r``, a change ``dJ`` of the
    Jacobian) raises the condition number, ``−1`` if it lowers it.

    The sign of ``g = (σ_r / σ₁) u₁ᵀ dJ v₁ − u_rᵀ dJ v_r``, which is that of
    :func:`condition_number_rate` and stays finite when ``σ_r = 0``.
    """
    ratio = sigma[-1] / sigma[0] if sigma[0] > 0.0 else 0.0
    g = ratio * U[:, 0].dot(dJ.dot(Vt[0])) - U[:, -1].dot(dJ.dot(Vt[-1]))
    return 1 if g >= 0.0 else -1


def singularity_scale(kappa: float, lower: float, hard_stop: float) -> float:
    """``1`` up to ``lower``, linearly down to ``0`` at ``hard_stop``, ``0`` beyond."""
    if kappa <= lower:
        return 1.0
    if kappa >= hard_stop:
        return 0.0
    return (hard_stop - kappa) / (hard_stop - lower)


# --------------------------------------------------------------------------- the task's chain


def chain_columns(
    robot: RobotModel, distal: int, base: int, column_mask: np.ndarray | None
) -> np.ndarray:
    """Velocity indices that can move ``distal`` relative to ``base`` (frame ids, ``-1`` is
    the world): the joints supporting exactly one of the two frames (a joint supporting both
    moves them together), without the floating base and the columns ``column_mask`` drops.

    These are the Jacobian's structurally non-zero columns, decided once: a column that is
    zero only at this configuration (a point on a joint axis) still counts.
    """
    model = robot.model

    def supports(frame: int) -> set[int]:
        if frame < 0:
            return set()
        return {int(j) for j in model.supports[model.frames[frame].parentJoint]} - {0}

    moving = supports(distal) ^ supports(base)
    columns = np.zeros(robot.nv, dtype=bool)
    for joint in moving:
        j = model.joints[joint]
        columns[j.idx_v : j.idx_v + j.nv] = True
    columns &= ~floating_base_mask(robot)
    if column_mask is not None:
        columns &= column_mask
    return np.flatnonzero(columns)


def link_jacobian_at(robot: RobotModel, data: pin.Data, distal: int, base: int) -> JacobianAt:
    """``jacobian_at(q)`` of a link task (:meth:`RobotModel.jacobian`'s twist of ``distal``
    relative to ``base`` in ``base`` axes), computed on ``data``, not on the robot's."""
    model = robot.model
    if robot.is_world(base):

        def world(q: np.ndarray) -> np.ndarray:
            return pin.computeFrameJacobian(model, data, q, distal, _LWA)

        return world

    def relative(q: np.ndarray) -> np.ndarray:
        # As RobotModel.jacobian, on another Data: its world Jacobians moved to the distal
        # origin in base axes.
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, distal, _WORLD)
        J -= pin.getFrameJacobian(model, data, base, _WORLD)
        frame = pin.SE3(data.oMf[base].rotation, data.oMf[distal].translation)
        return frame.toActionMatrixInverse() @ J

    return relative


# --------------------------------------------------------------------------- the guard


class SingularityGuard:
    """The singularity rule of one task: :meth:`scale` is the factor for this tick's ``b``.

    ``rows`` are the task's selected rows, ``columns`` the velocities of its chain
    (:func:`chain_columns`), ``jacobian_at`` its full Jacobian at another configuration
    (:func:`link_jacobian_at`). After each :meth:`scale`, ``kappa`` and ``factor`` are the
    condition number and the factor of that tick, ``toward`` whether ``b`` pointed toward
    the singularity (only computed once ``κ`` is above ``lower``).
    """

    def __init__(
        self,
        robot: RobotModel,
        rows: np.ndarray,
        columns: np.ndarray,
        jacobian_at: JacobianAt,
        lower: float,
        hard_stop: float,
    ) -> None:
        self.robot = robot
        self.rows, self.columns = rows, columns
        self.jacobian_at = jacobian_at
        self.lower, self.hard_stop = lower, hard_stop
        self.kappa = 1.0
        self.factor = 1.0
        self.toward = False
        self._J = np.zeros((len(rows), len(columns)))
        self._block = np.ix_(rows, columns)
        self._step = np.zeros(robot.nv)

    def scale(self, A: np.ndarray, b: np.ndarray) -> float:
        """The factor for ``b`` given the task's rows ``A`` (selected rows, all velocities)."""
        J = self._J
        np.take(A, self.columns, axis=1, out=J)
        self.toward, self.factor = False, 1.0
        # LAPACK gets Jᵀ = V Σ Uᵀ, Fortran-ordered without a copy. Below the lower threshold
        # the singular values decide alone (the cheaper SVD).
        _, sigma, _, info = lapack.dgesvd(J.T, compute_uv=0)
        self.kappa = condition_number(sigma) if info == 0 else math.inf
        if self.kappa <= self.lower or not b.any():  # far enough, or holding still
            return 1.0
        V, sigma, Ut, info = lapack.dgesvd(J.T, compute_uv=1, full_matrices=0)
        U, Vt = Ut.T, V.T
        if info != 0:  # LAPACK did not converge (a NaN in the Jacobian): hold the task
            self.factor = 0.0
            return 0.0
        u = U[:, -1] * self._sign(J, U, sigma, Vt)
        self.toward = float(u @ b) > 0.0
        if self.toward:
            self.factor = singularity_scale(self.kappa, self.lower, self.hard_stop)
        return self.factor

    def _sign(self, J: np.ndarray, U: np.ndarray, sigma: np.ndarray, Vt: np.ndarray) -> int:
        """Which of ``±u_r`` points toward the singularity (:func:`toward_singularity`)."""
        return toward_singularity(U, sigma, Vt, self.jacobian_derivative(J, Vt[-1]))

    def jacobian_derivative(self, J: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """``dJ = ∂J/∂q · δq`` of the restricted Jacobian ``J`` (at the robot's ``q``) along the
        chain's joint motion ``direction``: a forward difference over :data:`DIRECTION_STEP`."""
        step = self._step
        step[self.columns] = direction
        q = pin.integrate(self.robot.model, self.robot.q, DIRECTION_STEP * step)
        moved = self.jacobian_at(q)[self._block]
        moved -= J
        moved /= DIRECTION_STEP
        return moved

    def status(self, label: str) -> str | None:
        """The sentence saying the rule acts on task ``label`` at the last tick, or None."""
        if self.factor >= 1.0:
            return None
        if self.factor <= 0.0:
            return (
                f"{label}: stopped at a singularity (condition number {self.kappa:.1f} "
                f"≥ {self.hard_stop:g})"
            )
        percent = min(99, max(1, round(100 * self.factor)))  # never "0 %" nor "100 %"
        return (
            f"{label}: slowed to {percent} % near a singularity (condition number {self.kappa:.1f})"
        )


# --------------------------------------------------------------------------- stack keys

#: Largest threshold a stack may give: beyond ~1e8 the SVD cannot resolve ``σ_r`` (its
#: absolute error is ``ε σ₁``), and 1e6 is already far past any useful stop.
MAX_CONDITION_NUMBER = 1e6
LOWER = "lower_singularity_threshold"
HARD_STOP = "hard_stop_singularity_threshold"


def _threshold(value: Any, key: str) -> float | None:
    if value is None:
        return None
    return rules.number(
        value, f"{key} (a condition number)", 1.0, MAX_CONDITION_NUMBER, low_open=True
    )


#: The keys of a task type that takes the singularity rule (both optional, off by default).
SINGULARITY_KEYS = {
    LOWER: Key(
        _threshold,
        None,
        "condition number from which velocity toward a singularity slows (MoveIt Servo's name)",
    ),
    HARD_STOP: Key(
        _threshold,
        None,
        "condition number at which velocity toward a singularity stops (MoveIt Servo's name)",
    ),
}


def check_singularity_keys(spec: TaskSpec) -> None:
    """Both thresholds or neither, and ``lower < hard stop`` (a ``TaskType.check``)."""
    lower, hard_stop = spec.params[LOWER], spec.params[HARD_STOP]
    if (lower is None) != (hard_stop is None):
        given, missing = (LOWER, HARD_STOP) if hard_stop is None else (HARD_STOP, LOWER)
        raise spec.error(f"{given} needs {missing} too: give both thresholds or neither", given)
    if lower is not None and not lower < hard_stop:
        raise spec.error(
            f"{LOWER} ({lower:g}) must be smaller than {HARD_STOP} ({hard_stop:g}): the task "
            "slows down from the first and stops at the second",
            LOWER,
        )


def link_guard(task: LinkTask, base: int) -> SingularityGuard | None:
    """The guard of a link task expressed in frame id ``base``, or None without thresholds.

    A task whose selected rows outnumber the joints that move it is singular everywhere
    (a Jacobian with more rows than columns has ``σ_r = 0``): an error at the threshold key.
    """
    spec = task.spec
    lower, hard_stop = spec.params.get(LOWER), spec.params.get(HARD_STOP)
    if lower is None or hard_stop is None:
        return None
    robot = task.robot
    columns = chain_columns(robot, task.distal_id, base, task.column_mask)
    if len(columns) < len(task.rows):
        raise spec.error(
            f"the task's {len(task.rows)} rows are moved by {len(columns)} joints only: its "
            "condition number is infinite everywhere; select fewer rows with 'indices'",
            LOWER,
        )
    data = robot.model.createData()
    jacobian_at = link_jacobian_at(robot, data, task.distal_id, base)
    return SingularityGuard(robot, task.rows, columns, jacobian_at, lower, hard_stop)
