"""The configurable IK controller: a stack of tasks solved as a hierarchical QP each tick."""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.base import CartesianInterface, Hierarchy
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.solver.hqp import HierarchicalQp, HqpResult, LevelProblem
from cartesio_cli.stack.problem import Problem, TaskSpec
from cartesio_cli.stack.registry import Role
from cartesio_cli.stack.scene import SceneObject, scene_objects_from_list
from cartesio_cli.tasks.base import StackItem, Task
from cartesio_cli.tasks.collision import (
    WITNESSES_SHOWN,
    CollisionAvoidance,
    InequalityConstraint,
)
from cartesio_cli.tasks.factory import TaskFactory
from cartesio_cli.tasks.limits import BoundConstraint


class _LevelBuffer:
    """Preallocated rows of one level; tasks assemble straight into their slice of it.

    An inactive task keeps its rows with zero weight, so the level's size never changes.
    """

    def __init__(self, tasks: list[Task], nv: int) -> None:
        self.tasks = tasks
        m = sum(len(t.rows) for t in tasks)
        self.problem = LevelProblem(np.zeros((m, nv)), np.zeros(m), np.zeros(m))
        starts = np.cumsum([0] + [len(t.rows) for t in tasks])
        self.slices = [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)]
        for task, rows in zip(tasks, self.slices, strict=True):
            task.bind(self.problem.A[rows], self.problem.b[rows])
        self._zero_weights = [np.zeros(len(t.rows)) for t in tasks]

    def fill(self, dt: float, tick: int) -> None:
        for task in self.tasks:
            if task.active:
                task.update(dt, tick)
        if self.tasks:  # the weights of the level, in one copy
            np.concatenate(
                [
                    task.weights if task.active else zero
                    for task, zero in zip(self.tasks, self._zero_weights, strict=True)
                ],
                out=self.problem.w,
            )


class IkController(CartesianInterface):
    """Velocity-level hierarchical IK for a :class:`Problem` on a :class:`RobotModel`.

    Each tick, after ``robot.update(q)``, :meth:`update` advances the references and
    :meth:`solve` returns joint velocities (size nv) that respect every bound and inequality
    row (collision avoidance), priority by priority. It never returns NaN: a failed solve
    gives zero velocity (or, if only a lower level failed, the higher levels' solution).
    """

    name = "ik"

    def __init__(self, robot: RobotModel, problem: Problem, dt: float = 0.001) -> None:
        super().__init__(robot, problem, dt)
        specs: dict[str, TaskSpec] = {t.label: t for t in problem.all_tasks()}
        for spec in specs.values():
            dynamics = getattr(spec.task_type.implementation, "dynamics_level", False)
            if dynamics and not self._accepts_dynamics_items():
                raise spec.error(
                    f"{spec.type} belongs to the dynamics (joint torques, contact wrenches): "
                    f"it needs the 'acceleration' controller (load_controller('acceleration'))",
                    "type",
                )
        factory = TaskFactory(robot, specs)
        for level in problem.levels:
            for spec in level.tasks:
                if spec.task_type.role.constraint_only:
                    raise spec.error(
                        f"{spec.type} is a constraint: list it under 'constraints'", "type"
                    )
        self.levels: list[list[Task]] = [
            [factory.task(s) for s in lv.tasks] for lv in problem.levels
        ]
        self.bounds: list[BoundConstraint] = []
        self.equalities: list[Task] = []
        # Inequality rows (collision avoidance) shared by every level.
        self.inequalities: list[InequalityConstraint] = []
        for spec in problem.constraints:
            role = spec.task_type.role
            if role is Role.BOUND:
                self.bounds.append(factory.bound(spec))
            elif role is Role.INEQUALITY:
                self.inequalities.append(spec.task_type.implementation(spec, robot))
            else:
                self.equalities.append(factory.task(spec))
        self.regularizers = [factory.task(s) for s in problem.regularization_tasks]
        # Subtask parents that are not in the stack are built too: list them last.
        self.tasks: dict[str, Task] = factory.tasks
        self.solver = self._solver(robot.nv, problem)
        # Tasks listed under ``constraints`` are equalities above every level: they form a
        # leading level, so they are kept exactly whenever the bounds allow it.
        solved_levels = ([self.equalities] if self.equalities else []) + self.levels
        self._buffers = [_LevelBuffer(tasks, robot.nv) for tasks in solved_levels]
        self._reg_buffer = _LevelBuffer(self.regularizers, robot.nv) if self.regularizers else None
        self.lb = np.empty(robot.nv)
        self.ub = np.empty(robot.nv)
        rows = sum(c.max_rows for c in self.inequalities)
        self.G = np.zeros((rows, robot.nv))
        self.h_l = np.full(rows, -np.inf)
        self.h_u = np.full(rows, np.inf)
        self.inequality_rows = 0  # rows of G in use this tick
        self.tick = 0
        self._give_scene(robot, problem)
        self._register_tasks(self.tasks)

    @staticmethod
    def _solver(size: int, problem: Problem) -> HierarchicalQp:
        """The hierarchy's solver for ``size`` unknowns, with the stack's solver options."""
        options = problem.solver_options
        return HierarchicalQp(
            size, options.back_end, options.regularization, options.tolerance,
            damping=options.damping,
        )  # fmt: skip

    def _accepts_dynamics_items(self) -> bool:
        """Whether this controller's unknown is ``q̈`` (constraints from the dynamics)."""
        return False

    def _scene_users(self) -> list[CollisionAvoidance]:
        """The items that avoid obstacles (collision constraints and tasks)."""
        items = (*self.tasks.values(), *self.inequalities)
        return [item for item in items if isinstance(item, CollisionAvoidance)]

    def _safety_items(self) -> list[StackItem]:
        return [*self.tasks.values(), *self.inequalities, *self.bounds]

    def fixed_obstacle_names(self) -> set[str]:
        return {o.name for user in self._scene_users() for o in user.fixed_obstacles}

    def _obstacles_changed(self) -> None:
        obstacles = self.get_obstacles()
        for user in self._scene_users():
            user.set_runtime_obstacles(obstacles)

    def safety_status(self) -> list[str]:
        return [text for item in self._safety_items() if (text := item.safety_status())]

    def collision_witnesses(self) -> list[dict[str, Any]]:
        pairs = [pair for user in self._scene_users() for pair in user.witnesses()]
        return sorted(pairs, key=lambda pair: pair["distance"])[:WITNESSES_SHOWN]

    def _give_scene(self, robot: RobotModel, problem: Problem) -> None:
        """Hand the robot file's and the stack's scene objects to the items that avoid them
        (parsed only when one does: a stack without collision avoidance is untouched)."""
        users = self._scene_users()
        if not users:
            return
        objects: list[SceneObject] = []
        for entries, source, key in (
            (robot.config.scene, robot.config.source, "scene"),
            (problem.scene, problem.source, "scene"),
        ):
            try:
                objects += scene_objects_from_list(list(entries))
            except CartesioError as exc:
                raise CartesioError(exc.message, file=source, key=key) from None
        names = [o.name for o in objects]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise CartesioError(
                f"scene objects in both the robot file and the stack: {', '.join(twice)}",
                file=problem.source,
                key="scene",
            )
        for user in users:
            user.use_scene(objects, problem.source)

    def hierarchy(self) -> Hierarchy:
        return Hierarchy(
            [list(level) for level in self.levels],
            list(self.equalities),
            [(bound.label, bound.kind) for bound in self.bounds],
            [(item.label, item.kind) for item in self.inequalities],
        )

    def task(self, label: str) -> Task:
        """The task with this label (or name)."""
        if label in self.tasks:
            return self.tasks[label]
        for task in self.tasks.values():
            if task.name == label:
                return task
        from cartesio_cli.errors import unknown_name_error

        raise unknown_name_error("task", label, list(self.tasks))

    def compute_bounds(self) -> None:
        """Intersect every bound constraint into ``lb``/``ub`` for the current state."""
        self.lb.fill(-np.inf)
        self.ub.fill(np.inf)
        for bound in self.bounds:
            if bound.active:
                bound.apply(self.lb, self.ub, self.dt)
        crossed = self.lb > self.ub
        if np.count_nonzero(crossed):
            # Beyond a position limit: move back no faster than the velocity limit allows.
            lo, hi = self.lb[crossed], self.ub[crossed]
            safe = np.where(np.abs(lo) < np.abs(hi), lo, hi)
            self.lb[crossed] = safe
            self.ub[crossed] = safe

    def compute_inequalities(self) -> int:
        """Fill the active inequality rows at the top of ``G``/``h_l``/``h_u``; their number."""
        used = 0
        for constraint in self.inequalities:
            if constraint.active:
                used += constraint.fill(
                    self.G[used:], self.h_l[used:], self.h_u[used:], self.dt, self.tick
                )
        self.inequality_rows = used
        return used

    def solve(self) -> HqpResult:
        """Solve the stack for the robot's current state."""
        self.tick += 1
        dt, tick = self.dt, self.tick
        for buffer in self._buffers:
            buffer.fill(dt, tick)
        self.compute_bounds()
        G = h_l = h_u = None  # no rows: the solve is exactly the one without inequalities
        if self.inequalities and self.compute_inequalities():
            used = self.inequality_rows
            G, h_l, h_u = self.G[:used], self.h_l[:used], self.h_u[:used]
        regularizer = None
        if self._reg_buffer is not None:
            self._reg_buffer.fill(dt, tick)
            regularizer = self._reg_buffer.problem
        result = self.solver.solve(
            [b.problem for b in self._buffers],
            self.lb,
            self.ub,
            G,
            h_l,
            h_u,
            regularizer=regularizer,
            damped=any(c.blocking for c in self.inequalities if c.active),
            hard_first_level=bool(self.equalities),
        )
        self.last_result = result
        return result
