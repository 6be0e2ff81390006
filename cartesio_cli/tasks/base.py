"""Common machinery of velocity-level tasks: ``A v ≈ b`` with row and joint selection."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Protocol

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import FLOATING_BASE_NAMES, RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Reference, Role, TaskType


class StackItem:
    """What tasks and bound constraints share: the spec they are built from and the robot.

    ``kind`` and ``role`` are the class's registry name and role (see :func:`builtin_type`).
    """

    kind = "StackItem"
    role: ClassVar[Role]

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        self.spec = spec
        self.robot = robot
        self.name = spec.name
        self.label = spec.label
        self.active = spec.active

    def safety_status(self) -> str | None:
        """What this item's safety rule does at the last tick, as a short sentence naming it
        (``"Collision: 3 pairs near, closest arm1_7–leg1_3 at 12 mm"``), or None while it does
        not act. The faces show it: ``/cartesian/heartbeat``, the REPL, the web page."""
        return None

    def _joint_indices(self, names: list[str], key: str) -> list[int]:
        """Velocity indices of joints named by the spec's ``key`` (an error located there)."""
        try:
            return [self.robot.dof_index(j) for j in names]
        except CartesioError as exc:
            raise self.spec.error(exc.message, key, suggestions=exc.suggestions) from None


def builtin_type(
    implementation: type[StackItem], reference: Reference, *, summary: str, **fields: Any
) -> TaskType:
    """The registry record of a built-in class: named by its ``kind``, in its ``role``.

    ``fields`` are the record's other :class:`TaskType` fields (``keys``, ``parent_key``,
    ``rows_are_joints``, ``check``).
    """
    return TaskType(
        name=implementation.kind,
        role=implementation.role,
        reference=reference,
        implementation=implementation,
        summary=summary,
        **fields,
    )


class VelocityGuard(Protocol):
    """A rule that scales a task's commanded velocity ``b`` (the singularity rule)."""

    def scale(self, A: np.ndarray, b: np.ndarray) -> float:
        """The factor for this tick's ``b``, given the task's rows ``A``."""
        ...


class Task(StackItem, ABC):
    """A task of ``full_size`` rows, solved for joint velocities ``v`` (size nv).

    Each tick, :meth:`compute` fills the full Jacobian ``J``, the error ``e`` and the
    feed-forward velocity ``v_ff``; :meth:`update` turns them into the rows the solver sees::

        A = J[rows] (masked joints zeroed),   b = v_ff[rows] + (lambda / dt) * gains * e[rows]

    ``lambda`` keeps CartesI/O's meaning: the fraction of the error corrected in one period.
    A task with a ``velocity_guard`` then scales ``b`` by the guard's factor (the singularity
    rule of :mod:`cartesio_cli.tasks.singularity`); tasks without one pay nothing.

    Once bound to a level (:meth:`bind`), a task that keeps every row and every joint fills
    ``J`` in the level's matrix directly: ``J`` *is* ``A`` then. A task whose Jacobian never
    changes (``constant_jacobian``) has ``A`` assembled once.
    """

    kind = "Task"
    role = Role.TASK
    full_size = 0
    #: Whether ``J`` is set once, at construction (``compute`` only fills ``e``).
    constant_jacobian: ClassVar[bool] = False
    #: Scales ``b`` each tick when set (see :class:`VelocityGuard`).
    velocity_guard: VelocityGuard | None = None

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.lambda_ = spec.lambda_
        self.J = np.zeros((self.full_size, robot.nv))
        self.e = np.zeros(self.full_size)
        self.v_ff = np.zeros(self.full_size)
        self.gains = np.ones(self.full_size)
        self.rows = self._select_rows()
        self.column_mask = self._select_columns()
        self.weights = self._weights()
        m = len(self.rows)
        self._all_rows = m == self.full_size and bool(np.all(self.rows == np.arange(m)))
        self._masked_columns = (
            None if self.column_mask is None else np.flatnonzero(~self.column_mask)
        )
        # Whether bind() may make J the level's rows (every row, every joint, arrays owned).
        self._fills_level = self._all_rows and self._masked_columns is None
        self._assembled = False  # A holds J's rows (kept for a constant Jacobian)
        self._scaled = np.zeros(self.full_size)  # (lambda / dt) gains e + v_ff, every row
        self.A = np.zeros((m, robot.nv))
        self.b = np.zeros(m)
        self._tick = -1

    # ------------------------------------------------------------------ setup helpers
    def _select_rows(self) -> np.ndarray:
        spec, n = self.spec, self.full_size
        chosen = spec.indices if spec.indices is not None else None
        removed = spec.remove_indices or []
        key = "indices" if spec.indices is not None else "remove_indices"
        for i in (chosen or []) + removed:
            if not 0 <= i < n:
                raise spec.error(f"index {i} out of range for a {self.kind} task of size {n}", key)
        if chosen is not None:
            if len(set(chosen)) != len(chosen):
                raise spec.error(f"repeated index in {chosen}", key)
            return np.array(chosen, dtype=int)
        return np.array([i for i in range(n) if i not in removed], dtype=int)

    def _select_columns(self) -> np.ndarray | None:
        """Boolean mask of the velocity entries this task may use, or ``None`` for all."""
        spec = self.spec
        if spec.enabled_joints is not None:
            mask = np.zeros(self.robot.nv, dtype=bool)
            mask[self._joint_indices(spec.enabled_joints, "enabled_joints")] = True
            return mask
        if spec.disabled_joints is not None:
            mask = np.ones(self.robot.nv, dtype=bool)
            mask[self._joint_indices(spec.disabled_joints, "disabled_joints")] = False
            return mask
        return None

    def _weights(self) -> np.ndarray:
        w = self.spec.weight
        if isinstance(w, list):
            if len(w) not in (self.full_size, len(self.rows)):
                raise self.spec.error(
                    f"weight has {len(w)} entries, the task has {self.full_size} "
                    f"({len(self.rows)} selected)",
                    "weight",
                )
            full = np.asarray(w, dtype=float)
            return full[self.rows] if len(w) == self.full_size else full
        if isinstance(w, dict):
            raise self.spec.error(
                "a joint -> weight map is only allowed for Postural tasks", "weight"
            )
        return np.full(len(self.rows), float(w))

    def check_link(self, key: str, name: str | None) -> int:
        """Frame id of a link named by the spec's ``key``, with a clear error if unknown."""
        assert name is not None
        try:
            return self.robot.frame_id(name)
        except CartesioError as exc:
            raise self.spec.error(exc.message, key, suggestions=exc.suggestions) from None

    # ------------------------------------------------------------------ per tick
    @abstractmethod
    def compute(self) -> None:
        """Fill ``J``, ``e`` and ``v_ff`` from the robot's current state."""

    def refresh(self, tick: int) -> None:
        """Run :meth:`compute` once per tick (tasks may be shared by subtasks)."""
        if self._tick != tick:
            self._tick = tick
            self.compute()

    def update(self, dt: float, tick: int) -> None:
        """Compute the task for this tick and assemble ``A`` and ``b`` (in place)."""
        if self._tick != tick:
            self._tick = tick
            self.compute()
        if self.J is not self.A and not (self.constant_jacobian and self._assembled):
            self._assemble_rows()
        b = self.b
        if self._all_rows:
            np.multiply(self.e, self.gains, out=b)
            b *= self.lambda_ / dt
            b += self.v_ff
        else:
            scaled = self._scaled
            np.multiply(self.e, self.gains, out=scaled)
            scaled *= self.lambda_ / dt
            scaled += self.v_ff
            np.take(scaled, self.rows, out=b)
        if self.velocity_guard is not None:
            b *= self.velocity_guard.scale(self.A, b)

    def _assemble_rows(self) -> None:
        """``A = J[rows]`` with the masked joints' columns zeroed."""
        if self._all_rows:
            self.A[:] = self.J
        else:
            np.take(self.J, self.rows, axis=0, out=self.A)
        if self._masked_columns is not None:
            self.A[:, self._masked_columns] = 0.0
        self._assembled = True

    def bind(self, A: np.ndarray, b: np.ndarray) -> None:
        """Assemble into these arrays from now on (views into a level's matrices).

        A task that keeps every row and joint computes its Jacobian there from now on.
        """
        A[:] = self.A
        b[:] = self.b
        if self._fills_level:
            A[:] = self.J
            self.J = A
        self.A, self.b = A, b

    def error_norm(self) -> float:
        """Norm of the selected rows of the task error."""
        return float(np.linalg.norm(self.e[self.rows]))

    def reset_reference(self) -> None:  # noqa: B027 - optional hook
        """Make the current state the reference (hold)."""


class InequalityConstraint(StackItem):
    """Rows ``h_l <= G x <= h_u`` shared by every level (at most ``max_rows`` of them).

    ``x`` is the controller's unknown: joint velocities, or joint accelerations for the items
    with ``dynamics_level`` (which only the acceleration controller takes).
    """

    kind = "Inequality"
    role = Role.INEQUALITY
    max_rows = 0
    blocking = 0  # rows at their bound at the last fill (the solver is damped while any is)
    dynamics_level: ClassVar[bool] = False

    def fill(self, G: np.ndarray, h_l: np.ndarray, h_u: np.ndarray, dt: float, tick: int) -> int:
        """Write this tick's rows at the top of ``G``/``h_l``/``h_u``; return their number."""
        raise NotImplementedError


def floating_base_mask(robot: RobotModel) -> np.ndarray:
    """Boolean mask over velocities: True for the floating-base entries."""
    return np.array([n in FLOATING_BASE_NAMES for n in robot.dof_names], dtype=bool)
