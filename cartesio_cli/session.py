"""Composition root: files and flags -> robot, problem, controller, backend and loop.

Every face (CLI, tests, later the REPL and ROS server) builds its objects through here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

from cartesio_cli.backends.base import Backend, SimulatedBackend, simulation_of
from cartesio_cli.backends.kinematic import KinematicBackend
from cartesio_cli.controllers.registry import controller_class
from cartesio_cli.errors import CartesioError
from cartesio_cli.feedback.base import build_modules
from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.interface.targets import TargetSchedule
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.runtime.loop import ControlLoop, RunStats
from cartesio_cli.stack.loader import load_problem
from cartesio_cli.stack.problem import Problem


class Part(Protocol):
    """An optional piece of a session with one lifecycle (see :mod:`cartesio_cli.parts`)."""

    def attach(self, session: Session) -> None:
        """Start: hook into ``session`` (e.g. as an observer of every tick)."""
        ...

    def close(self) -> None:
        """Finish (once, when the session closes)."""
        ...

    def summary(self) -> str | None:
        """One line for the end-of-run report, or ``None``."""
        ...


P = TypeVar("P", bound=Part)


@dataclass
class Session:
    """Everything needed to run a stack."""

    problem: Problem
    robot: RobotModel
    backend: Backend
    loop: ControlLoop
    observers: list[Callable[[ControlLoop], None]] = field(default_factory=list)
    parts: list[Part] = field(default_factory=list)
    _closers: list[Callable[[], Any]] = field(default_factory=list)

    @classmethod
    def build(
        cls,
        stack: str | Path | Problem,
        robot: RobotSource | None = None,
        rate: float = 1000.0,
        backend: str = "kinematic",
        feedback: bool = False,
        controller: str | None = None,
    ) -> Session:
        """Load the stack and the robot, build the controller (``controller``: a registered
        name, :mod:`cartesio_cli.controllers`; default: the stack's ``controller:`` key, or
        ``ik``) and the chosen backend."""
        if not (isinstance(rate, int | float) and math.isfinite(rate) and 0 < rate <= 1e6):
            raise CartesioError(f"the control rate must be a number in (0, 1e6] Hz, got {rate!r}")
        problem = stack if isinstance(stack, Problem) else load_problem(stack)
        model = RobotModel((robot or RobotSource()).config(problem))
        dt = 1.0 / rate
        name = controller or problem.controller or "ik"
        try:
            implementation = controller_class(name)
        except CartesioError as exc:  # the stack's `controller:` key may name it
            raise exc.located(file=problem.source) from None
        ci: CartesianInterface = implementation(model, problem, dt)
        schedule = TargetSchedule(ci, problem.targets) if problem.targets else None
        robot_backend = make_backend(backend, model, feedback, problem.scene)
        loop = ControlLoop(model, ci, robot_backend, dt, schedule, feedback=feedback)
        loop.modules = build_modules(problem.feedback, ci, problem.source)
        session = cls(problem, model, robot_backend, loop)
        ci.driver = session.step  # offline: waiting advances control time
        return session

    @property
    def controller(self) -> CartesianInterface:
        """The running controller (it changes on :meth:`ControlLoop.load_controller`): any
        CartesianInterface implementation, so a controller from an entry point works
        everywhere a session is used."""
        return self.loop.controller

    # ------------------------------------------------------------------ running
    def step(self) -> None:
        """One tick, then the observers (recorder, video, pacing)."""
        self.loop.tick()
        for observer in self.observers:
            observer(self.loop)

    def run(self, duration: float) -> RunStats:
        """Run the loop for ``duration`` seconds, calling the observers after every tick."""
        try:
            for _ in range(int(round(duration / self.loop.dt))):
                self.step()
            self.robot.update(self.loop.q)
            return self.loop.stats
        finally:
            self.close()

    def add_closer(self, closer: Callable[[], Any]) -> None:
        """Call ``closer()`` when the session closes (after :meth:`run`, or on :meth:`close`)."""
        self._closers.append(closer)

    def close(self) -> None:
        """Close every part, last attached first (safe to call twice). A closer that fails
        does not keep the others from closing: the first failure is raised after them all."""
        failure: BaseException | None = None
        while self._closers:
            try:
                self._closers.pop()()
            except Exception as exc:  # every closer must run
                failure = failure or exc
        if failure is not None:
            raise failure

    def attach(self, part: P) -> P:
        """Start an optional part (video, pacing, recording...: :mod:`cartesio_cli.parts`);
        it is closed with the session and reports in :meth:`summaries`."""
        part.attach(self)
        self.parts.append(part)
        self.add_closer(part.close)
        return part

    def summaries(self) -> list[str]:
        """Each attached part's line for the run's report (pacing, video, recording...)."""
        return [line for part in self.parts if (line := part.summary())]

    def simulation(self) -> SimulatedBackend:
        """The simulator backend; a clear error on another backend."""
        sim = simulation_of(self.backend)
        if sim is None:
            raise CartesioError("rendering and the viewer need --backend mujoco")
        return sim


def make_backend(
    name: str,
    robot: RobotModel,
    feedback: bool = False,
    scene: list[dict[str, Any]] | None = None,
) -> Backend:
    """A backend by name: ``kinematic`` or ``mujoco``.

    MuJoCo scene objects are the robot file's ``scene:`` followed by the stack's.
    """
    if name == "kinematic":
        return KinematicBackend(robot.q_home, robot.nv)
    if name == "mujoco":
        try:
            from cartesio_cli.backends.mujoco import MujocoBackend
            from cartesio_cli.backends.mujoco_scene import scene_objects_from_list
        except ImportError as exc:
            raise CartesioError(f"the MuJoCo backend is not available: {exc}") from None
        try:
            objects = scene_objects_from_list(list(robot.config.scene) + list(scene or []))
            sim: SimulatedBackend = MujocoBackend(robot, objects=objects, feedback=feedback)
            return sim
        except ValueError as exc:
            raise CartesioError(
                f"MuJoCo scene: {exc}", file=robot.config.source, key="mujoco/scene"
            ) from None
    raise CartesioError(f"unknown backend '{name}' (available: kinematic, mujoco)")
