"""The problem description: task specifications, levels and the whole stack.

A :class:`Problem` is what a stack YAML file means. It can also be written in Python with
OpenSoT's "Math of Tasks" operators::

    problem = (wheels / (left_arm + right_arm) / 0.1 * postural) << joint_limits << vel_limits
    problem = (arm % [0, 1, 2]) / postural          # a subset of rows

``/`` stacks levels by hard priority, ``+`` sums tasks inside a level (soft priority),
``*`` scales a task's weight, ``%`` selects rows and ``<<`` adds a constraint.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cartesio_cli.errors import CartesioError
from cartesio_cli.stack.registry import Role, TaskType, task_type

Weight = float | list[float] | dict[str, float]


@dataclass
class TaskSpec:
    """One task or constraint as described in a stack (validated for types, not for a robot).

    The common keys are fields; the keys of the type (``distal_link``, ``limits``...) are in
    ``params``, parsed by the type's :class:`~cartesio_cli.stack.registry.TaskType` record.
    ``lines`` maps each YAML key to its line, so that errors found later, when the task is
    built against a robot, can still name the file and line. Build specs with
    :func:`cartesio_cli.stack.task_parser.parse_task` (or the builders), which validate them.
    """

    label: str
    type: str
    name: str = ""
    active: bool = True
    lambda_: float = 1.0
    # The acceleration controller's derivative gain times dt (None: critically damped).
    lambda2: float | None = None
    # The acceleration controller's gains given directly (1/s², 1/s): ``kp`` instead of
    # ``lambda / dt²``, ``kd`` instead of ``lambda2 / dt``.
    kp: float | None = None
    kd: float | None = None
    weight: Weight = 1.0
    indices: list[int] | None = None
    remove_indices: list[int] | None = None
    disabled_joints: list[str] | None = None
    enabled_joints: list[str] | None = None
    params: dict[str, Any] = field(default_factory=dict)  # the type's keys, parsed
    file: Path | None = None
    line: int | None = None
    lines: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name:
            self.name = self.label

    @property
    def task_type(self) -> TaskType:
        """The registry record of this spec's type."""
        return task_type(self.type)

    @property
    def is_bound(self) -> bool:
        """Whether this is a bound constraint (joint or velocity limits), not rows."""
        return self.task_type.role is Role.BOUND

    @property
    def base_link(self) -> str:
        """The frame the task is expressed in (``world`` for types without a base link)."""
        return str(self.params.get("base_link", "world"))

    @property
    def distal_link(self) -> str | None:
        """The link the task moves, for types that have one."""
        return self.params.get("distal_link")

    @property
    def parent(self) -> str | None:
        """The label of the task this one refines (a Subtask's ``task``), if any."""
        key = self.task_type.parent_key
        return self.params.get(key) if key else None

    def error(self, message: str, key: str | None = None, **kw: Any) -> CartesioError:
        """A :class:`CartesioError` located at this task (and key) in its file."""
        line = self.lines.get(key, self.line) if key else self.line
        return CartesioError(message, file=self.file, line=line, task=self.label, key=key, **kw)

    # ------------------------------------------------------------------ Math of Tasks
    def __add__(self, other: TaskSpec | Level) -> Level:
        return Level([self]) + other

    def __truediv__(self, other: TaskSpec | Level | Problem) -> Problem:
        return Problem.of(self) / other

    def __rmul__(self, weight: float) -> TaskSpec:
        return self.__mul__(weight)

    def __mul__(self, weight: float) -> TaskSpec:
        scaled = copy.deepcopy(self)
        if isinstance(scaled.weight, dict):
            scaled.weight = {k: v * weight for k, v in scaled.weight.items()}
        elif isinstance(scaled.weight, list):
            scaled.weight = [w * weight for w in scaled.weight]
        else:
            scaled.weight = scaled.weight * weight
        return scaled

    def __mod__(self, indices: list[int]) -> TaskSpec:
        subset = copy.deepcopy(self)
        subset.indices = list(indices)
        return subset

    def __lshift__(self, constraint: TaskSpec) -> Problem:
        return Problem.of(self) << constraint


@dataclass
class Level:
    """Tasks of equal hard priority, traded off by their weights."""

    tasks: list[TaskSpec]

    def __add__(self, other: TaskSpec | Level) -> Level:
        more = other.tasks if isinstance(other, Level) else [other]
        return Level(self.tasks + more)

    def __truediv__(self, other: TaskSpec | Level | Problem) -> Problem:
        return Problem.of(self) / other

    def __lshift__(self, constraint: TaskSpec) -> Problem:
        return Problem.of(self) << constraint


#: Levenberg–Marquardt damping [s²/m²], while a collision row blocks the motion (a pair
#: within 1 mm of its safety distance): each level then also costs ``damping · Σ w b²`` per
#: unit velocity², ``b`` the velocities its tasks ask for. Negligible while tasks track (a
#: 1 mm error at lambda 0.05 and 1 kHz asks 50 mm/s: 2.5e-6), it stops a target that cannot be
#: reached (a hand pushed into an obstacle, asking metres per second) from driving the joints
#: between their bounds tick after tick (Sugihara, "Solvability-unconcerned inverse kinematics
#: by the Levenberg–Marquardt method", IEEE T-RO 2011).
DEFAULT_DAMPING = 1e-3
#: Largest damping a stack may set.
MAX_DAMPING = 1.0


@dataclass
class SolverOptions:
    """``solver_options`` of a stack."""

    regularization: float = 1e-6
    damping: float = DEFAULT_DAMPING
    back_end: str = "piqp"
    front_end: str = "ihqp"
    tolerance: float = 1e-9


@dataclass
class Problem:
    """A validated stack: hard-priority levels, constraints and solver options."""

    levels: list[Level]
    constraints: list[TaskSpec] = field(default_factory=list)
    regularization_tasks: list[TaskSpec] = field(default_factory=list)
    solver_options: SolverOptions = field(default_factory=SolverOptions)
    robot: Path | None = None
    targets: dict[str, dict[str, Any]] = field(default_factory=dict)
    scene: list[dict[str, Any]] = field(default_factory=list)
    feedback: list[dict[str, Any]] = field(default_factory=list)
    controller: str | None = None  # the controller the stack is written for (None: ik)
    source: Path | None = None
    warnings: list[str] = field(default_factory=list)
    # Tasks defined in the file and used only as a Subtask's parent (not listed in a level):
    # CartesI/O needs the parent to be defined, not stacked.
    subtask_parents: list[TaskSpec] = field(default_factory=list)

    @classmethod
    def of(cls, item: TaskSpec | Level | Problem) -> Problem:
        """Wrap a task, a level or a problem into a problem."""
        if isinstance(item, Problem):
            return item
        return cls(levels=[item if isinstance(item, Level) else Level([item])])

    def __truediv__(self, other: TaskSpec | Level | Problem) -> Problem:
        below = Problem.of(other)
        return Problem(
            levels=self.levels + below.levels,
            constraints=self.constraints + below.constraints,
            solver_options=self.solver_options,
        )

    def __lshift__(self, constraint: TaskSpec) -> Problem:
        return Problem(
            levels=self.levels,
            constraints=self.constraints + [constraint],
            regularization_tasks=self.regularization_tasks,
            solver_options=self.solver_options,
        )

    def all_tasks(self) -> list[TaskSpec]:
        """Every task and constraint spec, levels first, subtask parents last."""
        return (
            [t for lv in self.levels for t in lv.tasks]
            + self.constraints
            + self.regularization_tasks
            + self.subtask_parents
        )
