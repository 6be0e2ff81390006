"""The control loop: one tick reads the robot, updates references, solves and commands."""

from __future__ import annotations

import time as _time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cartesio_cli.backends.base import Backend, simulation_of
from cartesio_cli.controllers.registry import controller_class
from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.faults import FaultLog
from cartesio_cli.feedback.base import FeedbackModule
from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.interface.planning import Planner, chain
from cartesio_cli.interface.targets import TargetSchedule
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.runtime.commands import Command, CommandQueue
from cartesio_cli.runtime.safety import OBSTACLE_COMMANDS, safety_report
from cartesio_cli.solver.hqp import HqpResult
from cartesio_cli.stack.problem import Problem
from cartesio_cli.validation import quote


@dataclass
class RunStats:
    """What a run measured: per-tick compute time, limit violations, solver outcomes."""

    # The last 10 minutes at 1 kHz: a long-running server must not grow without bound.
    tick_times: deque[float] = field(default_factory=lambda: deque(maxlen=600_000))
    position_violations: int = 0
    velocity_violations: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    qp_levels: int = 0
    messages: list[str] = field(default_factory=list)

    def record(self, result: HqpResult, seconds: float) -> None:
        """Account for one tick."""
        self.tick_times.append(seconds)
        self.statuses[result.status] = self.statuses.get(result.status, 0) + 1
        self.qp_levels += sum(1 for s in result.level_status if s != "closed-form")
        if result.message and len(self.messages) < 5:
            self.messages.append(result.message)

    def percentiles_us(self) -> tuple[float, float, float]:
        """Median, p99 and max tick time in microseconds."""
        t = np.asarray(self.tick_times) * 1e6
        if t.size == 0:
            return (0.0, 0.0, 0.0)
        return float(np.median(t)), float(np.percentile(t, 99)), float(t.max())


class ControlLoop:
    """Runs the controller against a backend at a fixed period (as fast as possible).

    One tick (timed): read the state, update the model, advance the target schedule, solve
    the hierarchy, integrate the velocities into the commanded configuration, write it.
    With ``feedback`` the measured state is fed back; otherwise the loop integrates its own
    command (open loop, as CartesI/O does on a position-controlled robot).
    """

    def __init__(
        self,
        robot: RobotModel,
        controller: CartesianInterface,
        backend: Backend,
        dt: float,
        schedule: TargetSchedule | None = None,
        feedback: bool = False,
    ) -> None:
        self.robot = robot
        self.controller = controller
        self.backend = backend
        self.dt = dt
        self.schedule = schedule
        self.feedback = feedback
        self.time = 0.0
        self.ticks = 0
        self.q = backend.read().q.copy()  # the state the model is updated with
        self.q_cmd = self.q.copy()  # the last joint position reference sent
        self.v = np.zeros(robot.nv)
        self.stats = RunStats()
        self.commands = CommandQueue()
        # Called with (time, command, error message or None) for every applied command.
        self.command_listeners: list[Callable[[float, Command, str | None], None]] = []
        # Called with (time, machine=, source=, target=, event=) by a record_transition command.
        self.transition_listeners: list[Callable[..., None]] = []
        self.last_compute_time = 0.0
        self.modules: list[FeedbackModule] = []  # run between reading the robot and solving
        self.faults = FaultLog()
        controller.faults = self.faults
        self.planner: Planner = controller.planner
        self.failed_modules: set[str] = set()  # modules that raised: no longer run

    def tick(self) -> HqpResult:
        """One control period: apply queued commands, then read, solve, command."""
        start = _time.perf_counter()
        self._apply_commands()
        state = self.backend.read() if (self.feedback or self.modules) else None
        if self.feedback and state is not None:
            self.q = state.q.copy()
        # The model's velocity: measured in closed loop, else the last command (the
        # acceleration controller starts each tick from it).
        self.robot.update(self.q, state.v if self.feedback and state is not None else self.v)
        if state is not None:
            self._update_modules(state)
        if self.schedule is not None:
            try:
                self.schedule.update(self.time)
            except Exception as exc:  # a target the robot cannot take: drop the schedule
                self.faults.record("stack targets", exc)
                self.schedule = None
        try:
            result = self.controller.update(self.time, self.dt)
        except Exception as exc:  # never stop the robot on a solver or task failure
            message = self.faults.record(f"controller '{self.controller.name}'", exc)
            result = HqpResult(np.zeros(self.robot.nv), "failed", message)
            self.controller.last_result = result
        self.v = result.x
        if self.feedback:
            # Closed loop: kinematics from the measured state, but the position reference
            # integrates the previous reference (a servo fed q_meas + v·dt would barely move).
            self.q_cmd = self.robot.integrate(self.q_cmd, self.v, self.dt)
            r = self.robot
            self.q_cmd[r.limited_q] = np.clip(
                self.q_cmd[r.limited_q], r.q_lower[r.limited_v], r.q_upper[r.limited_v]
            )
        else:
            self.q_cmd = self.robot.integrate(self.q, self.v, self.dt)
            self.q = self.q_cmd
        torque = self.controller.last_torque
        if torque is None:
            self.backend.write(self.q_cmd, self.v)
        else:
            self.backend.write(self.q_cmd, self.v, torque)
        elapsed = _time.perf_counter() - start
        self.last_compute_time = elapsed
        self.backend.step(self.dt)
        self.time += self.dt
        self.ticks += 1
        pos, vel = self.robot.limit_violation(self.q_cmd, self.v)
        self.stats.position_violations += pos
        self.stats.velocity_violations += vel
        self.stats.record(result, elapsed)
        return result

    def _update_modules(self, state: Any) -> None:
        for module in self.modules:
            if module.name in self.failed_modules:
                continue
            try:
                module.update(self.controller, state, self.dt)
            except Exception as exc:  # a failing module stops running, the loop goes on
                self.faults.record(f"feedback module '{module.name}'", exc)
                self.failed_modules.add(module.name)

    def execute(
        self, command: Command, prepared: dict[str, Any] | None = None, refresh: bool = True
    ) -> Any:
        """Apply a command now, in the calling thread, and tell the command listeners.

        Only for the thread that drives the loop (offline runs, behaviours in-process);
        other threads submit to :attr:`commands`. Raises the command's :class:`CartesioError`.
        ``refresh=False``: the model is already at the loop's state (a batch of commands).
        """
        error: str | None = None
        try:
            if refresh:
                self.robot.update(self.q)
            if prepared is None:
                command.validate()
                prepared = command.prepare()
            return self._dispatch(command, prepared)
        except CartesioError as exc:
            error = exc.format()
            raise
        except Exception as exc:  # a bug in a command must not stop the robot
            error = f"internal error: {type(exc).__name__}: {quote(str(exc), 200)}"
            raise CartesioError(error, task=command.task) from exc
        finally:
            for listener in self.command_listeners:
                listener(self.time, command, error)

    def _dispatch(self, command: Command, args: dict[str, Any]) -> Any:
        """Run a validated, prepared command: a global one on the loop, a task's on its handle
        of the current controller."""
        if command.task is None:
            if command.method == "reset":
                return self.controller.reset()
            if command.method == "set_module":
                return self.module(str(args["name"])).set_enabled(bool(args["enabled"]))
            if command.method == "set_contact":
                setter = getattr(self.controller, "set_contact", None)
                if setter is None:
                    raise CartesioError(
                        f"the {self.controller.name} controller has no contacts (the "
                        "acceleration controller with DynamicFeasibility has)"
                    )
                return setter(str(args["link"]), bool(args["active"]))
            if command.method == "record_transition":
                for listener in self.transition_listeners:
                    listener(self.time, **args)
                return None
            if command.method in OBSTACLE_COMMANDS:
                getattr(self.controller, command.method)(**args)
                simulation = simulation_of(self.backend)
                if simulation is not None:
                    simulation.show_obstacles(self.controller.get_obstacles())
                return None
            if command.method == "get_safety":
                return safety_report(self.controller)
            return self.load_controller(str(args["name"]), args.get("stack")).name
        handle = self.controller.get_task(command.task)
        method = getattr(handle, command.method, None)
        if method is None:
            raise CartesioError(
                f"a {handle.kind} task has no '{command.method}'", task=command.task
            )
        return method(**args)

    def _apply_commands(self) -> None:
        items = self.commands.drain()
        if items:  # one kinematics update for the batch: commands do not move the robot
            self.robot.update(self.q)
        for item in items:
            future = item.future
            if not future.set_running_or_notify_cancel():
                continue  # its caller gave up waiting before the loop got to it
            try:
                value = self.execute(item.command, item.prepared, refresh=False)
            except CartesioError as exc:
                future.set_exception(exc)
                continue
            if isinstance(value, Future):  # planned outside the tick: done when the plan is
                chain(value, future)
            else:
                future.set_result(value)

    def use_planner(self, planner: Planner) -> None:
        """Plan waypoints with ``planner`` from now on (this controller and the next ones)."""
        self.planner = planner
        self.controller.planner = planner

    def module(self, name: str) -> FeedbackModule:
        """A feedback module by name."""
        for module in self.modules:
            if module.name == name:
                return module
        raise unknown_name_error("feedback module", name, [m.name for m in self.modules])

    def load_controller(self, name: str, problem: Problem | None = None) -> CartesianInterface:
        """Replace the running controller by the implementation registered as ``name``.

        The new controller starts from the robot's current state (every reference is the
        current pose), so the joint positions are continuous across the swap.
        """
        cls = controller_class(name)
        self.robot.update(self.q)
        controller = cls(self.robot, problem or self.controller.problem, self.dt)
        controller.time = self.time
        controller.driver = self.controller.driver
        controller.faults = self.faults
        controller.planner = self.planner
        controller.set_obstacles(self.controller.get_obstacles())
        self.controller = controller
        self.schedule = None  # the targets belonged to the previous controller's tasks
        return controller

    def run(
        self, duration: float, on_tick: Callable[[ControlLoop], None] | None = None
    ) -> RunStats:
        """Run for ``duration`` seconds of control time."""
        for _ in range(int(round(duration / self.dt))):
            self.tick()
            if on_tick is not None:
                on_tick(self)
        self.robot.update(self.q)
        return self.stats
