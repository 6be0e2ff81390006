"""Composition root: files and flags -> robot, problem, controller, backend and loop.

Every face (CLI, tests, later the REPL and ROS server) builds its objects through here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cartesio_cli.backends.base import Backend
from cartesio_cli.backends.kinematic import KinematicBackend
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.feedback.base import build_modules
from cartesio_cli.interface.targets import TargetSchedule
from cartesio_cli.robot.config import RobotConfig
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.runtime.loop import ControlLoop, RunStats
from cartesio_cli.runtime.pacing import WallClockPacer
from cartesio_cli.stack.loader import load_problem
from cartesio_cli.stack.problem import Problem


@dataclass
class RobotSource:
    """Where the robot comes from: a robot file, or a bare URDF (+ SRDF)."""

    robot_file: Path | None = None
    urdf: str | None = None
    srdf: str | None = None
    floating_base: bool = False
    home: str | None = None

    def config(self, problem: Problem | None = None) -> RobotConfig:
        """The robot configuration, falling back to the stack's ``robot:`` key."""
        if self.urdf is not None:
            data: dict[str, object] = {"urdf": self.urdf, "floating_base": self.floating_base}
            if self.srdf is not None:
                data["srdf"] = self.srdf
            if self.home is not None:
                data["home"] = self.home
            return RobotConfig.from_dict(data, base_dir=Path.cwd())
        path = self.robot_file or (problem.robot if problem is not None else None)
        if path is None:
            where = problem.source if problem is not None else None
            raise CartesioError(
                "no robot given: add 'robot: <robot file>' to the stack, or pass --robot FILE "
                "or --urdf FILE [--srdf FILE] [--floating-base]",
                file=where,
            )
        return RobotConfig.load(path)


@dataclass
class Session:
    """Everything needed to run a stack."""

    problem: Problem
    robot: RobotModel
    backend: Backend
    loop: ControlLoop
    observers: list[Callable[[ControlLoop], None]] = field(default_factory=list)
    pacer: WallClockPacer | None = None  # set by pace_to_wall_clock()
    _closers: list[Callable[[], Any]] = field(default_factory=list)

    @classmethod
    def build(
        cls,
        stack: str | Path | Problem,
        robot: RobotSource | None = None,
        rate: float = 1000.0,
        backend: str = "kinematic",
        feedback: bool = False,
    ) -> Session:
        """Load the stack and the robot, build the controller and the chosen backend."""
        if not (isinstance(rate, int | float) and math.isfinite(rate) and 0 < rate <= 1e6):
            raise CartesioError(f"the control rate must be a number in (0, 1e6] Hz, got {rate!r}")
        problem = stack if isinstance(stack, Problem) else load_problem(stack)
        model = RobotModel((robot or RobotSource()).config(problem))
        dt = 1.0 / rate
        controller = IkController(model, problem, dt)
        schedule = TargetSchedule(controller, problem.targets) if problem.targets else None
        robot_backend = make_backend(backend, model, feedback, problem.scene)
        loop = ControlLoop(model, controller, robot_backend, dt, schedule, feedback=feedback)
        loop.modules = build_modules(problem.feedback, controller, problem.source)
        session = cls(problem, model, robot_backend, loop)
        controller.driver = session.step  # offline: waiting advances control time
        return session

    @property
    def controller(self) -> IkController:
        """The running controller (it changes on :meth:`ControlLoop.load_controller`)."""
        return self.loop.controller  # type: ignore[return-value]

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
        """Finish videos and close viewers (safe to call twice)."""
        while self._closers:
            self._closers.pop()()

    def pace_to_wall_clock(self) -> WallClockPacer:
        """Run no faster than real time."""
        pacer = WallClockPacer(self.loop.dt)
        self.observers.append(lambda loop: pacer.wait(loop.last_compute_time))
        self.pacer = pacer
        return pacer

    def _simulation(self) -> Any:
        if self.backend.name != "mujoco":
            raise CartesioError("rendering and the viewer need --backend mujoco")
        return self.backend

    def record_video(self, path: Path, width: int = 640, height: int = 480, fps: int = 30) -> None:
        """Write an MP4 of the simulation (offscreen rendering, headless with OSMesa/EGL)."""
        from cartesio_cli.backends.render import Renderer, RenderUnavailableError, VideoWriter

        sim = self._simulation()
        try:
            renderer = Renderer(sim.model, width, height)
        except RenderUnavailableError as exc:
            raise CartesioError(f"cannot render offscreen: {exc}") from None
        writer = VideoWriter(path, fps=fps)

        def record(_loop: ControlLoop) -> None:
            writer.record(renderer, sim.data)

        self.observers.append(record)
        self._closers += [renderer.close, writer.close]

    def snapshot(self, path: Path, width: int = 640, height: int = 480) -> None:
        """Save a PNG of the simulation's current state."""
        from cartesio_cli.backends.render import Renderer, RenderUnavailableError

        sim = self._simulation()
        try:
            renderer = Renderer(sim.model, width, height)
        except RenderUnavailableError as exc:
            raise CartesioError(f"cannot render offscreen: {exc}") from None
        try:
            renderer.snapshot(sim.data, path)
        finally:
            renderer.close()

    def open_viewer(self) -> None:
        """MuJoCo's passive viewer, synced every tick (needs a display)."""
        import os

        from cartesio_cli.backends.render import open_viewer

        sim = self._simulation()
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise CartesioError("--viewer needs a display (DISPLAY is not set); try --video")
        viewer = open_viewer(sim.model, sim.data)
        self.observers.append(lambda _loop: viewer.sync())
        self._closers.append(viewer.close)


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
            return MujocoBackend(robot, objects=objects, feedback=feedback)
        except ValueError as exc:
            raise CartesioError(
                f"MuJoCo scene: {exc}", file=robot.config.source, key="mujoco/scene"
            ) from None
    raise CartesioError(f"unknown backend '{name}' (available: kinematic, mujoco)")
