"""Run a behaviour to its end: state by state, every transition recorded, bounded in time."""

from __future__ import annotations

import importlib.util
import inspect
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cartesio_cli.behave.checks import StateChecks, state_checks
from cartesio_cli.behave.machine import Behaviour, check_behaviour
from cartesio_cli.behave.robot import Robot
from cartesio_cli.behave.steps import BehaviourTimeoutError
from cartesio_cli.errors import CartesioError
from cartesio_cli.textfiles import read_text

__all__ = [
    "BehaviourResult",
    "BudgetedRobot",
    "Listener",
    "Transition",
    "load_behaviour",
    "run_behaviour",
]


@dataclass(frozen=True)
class Transition:
    """One state change: when (control and wall time), from where, by which event, why."""

    time: float
    wall: float
    source: str
    target: str
    event: str
    duration: float
    message: str | None = None


@dataclass
class BehaviourResult:
    """How a behaviour ended."""

    name: str
    success: bool
    final_state: str
    message: str | None
    transitions: list[Transition] = field(default_factory=list)
    duration: float = 0.0
    wall: float = 0.0
    metrics: dict[str, Any] = field(default_factory=dict)
    traceback: str | None = None


class BudgetedRobot:
    """A :class:`Robot` whose waits never go past the behaviour's time budget."""

    def __init__(self, robot: Robot, budget: float) -> None:
        self._robot = robot
        self.deadline = robot.time + budget
        self.budget = budget

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Like the robot's, but raises :class:`BehaviourTimeoutError` when the budget runs out."""
        remaining = self.deadline - self._robot.time
        if timeout <= remaining:
            return self._robot.wait_until(condition, timeout)
        if self._robot.wait_until(condition, max(0.0, remaining)):
            return True
        raise BehaviourTimeoutError(f"the behaviour ran out of its {self.budget:g} s budget")


Listener = Callable[[Transition], None]


def run_behaviour(
    behaviour: Behaviour,
    robot: Robot,
    listeners: list[Listener] | None = None,
    on_state: Callable[[str, float], None] | None = None,
) -> BehaviourResult:
    """Execute ``behaviour`` on ``robot`` until it reaches a final state.

    ``listeners`` get every :class:`Transition` (progress display, recorder);
    ``on_state(state, time)`` is called when a state's work starts. When the robot is
    simulated, each state's :attr:`Behaviour.checks` are measured around its work and a
    violated one fails it. Never raises for what the behaviour or the robot does: errors
    become the failure transition.
    """
    check_behaviour(type(behaviour))
    budgeted = BudgetedRobot(robot, type(behaviour).budget)
    start, wall_start = robot.time, time.perf_counter()
    transitions: list[Transition] = []
    trace: str | None = None
    while not behaviour.finished:
        state = behaviour.state_id
        entered = robot.time
        if on_state is not None:
            on_state(state, entered)
        message: str | None = None
        checks = state_checks(type(behaviour), state) if robot.simulation is not None else ()
        measuring = StateChecks(behaviour, budgeted, state, checks)
        try:
            measuring.begin()
            outcome = getattr(behaviour, f"do_{state}")(budgeted) or behaviour.success_event
            measuring.finish()
        except CartesioError as exc:
            outcome, message = behaviour.failure_event, f"{state}: {exc.format()}"
        except Exception as exc:  # a bug in the behaviour: fail, keep the traceback
            outcome = behaviour.failure_event
            message = f"{state}: {type(exc).__name__}: {exc}"
            trace = traceback.format_exc()
        finally:
            measuring.stop()
        allowed = [event.id for event in behaviour.allowed_events]
        if outcome not in allowed:
            message = (
                f"{state}: outcome '{outcome}' has no transition (allowed: {', '.join(allowed)})"
            )
            outcome = behaviour.failure_event
        if outcome == behaviour.failure_event:
            behaviour.failure = message or f"{state}: aborted"
        behaviour.send(outcome)
        transition = Transition(
            time=robot.time,
            wall=time.perf_counter() - wall_start,
            source=state,
            target=behaviour.state_id,
            event=str(outcome),
            duration=robot.time - entered,
            message=message,
        )
        transitions.append(transition)
        for listener in listeners or ():
            listener(transition)
    return BehaviourResult(
        name=type(behaviour).__name__,
        success=behaviour.is_success,
        final_state=behaviour.state_id,
        message=behaviour.failure,
        transitions=transitions,
        duration=robot.time - start,
        wall=time.perf_counter() - wall_start,
        metrics=dict(behaviour.metrics),
        traceback=trace,
    )


def load_behaviour(path: str | Path) -> type[Behaviour]:
    """The behaviour class defined in a Python file.

    The file's ``BEHAVIOUR`` variable names it; otherwise the file must define exactly one
    :class:`Behaviour` subclass.
    """
    path = Path(path)
    source = read_text(path, "behaviour file")
    if path.suffix != ".py":
        raise CartesioError("a behaviour file is a Python file (.py)", file=path)
    try:
        compile(source, str(path), "exec")
    except (SyntaxError, ValueError) as exc:
        line = getattr(exc, "lineno", None)
        raise CartesioError(
            f"not valid Python: {exc.msg if isinstance(exc, SyntaxError) else exc}",
            file=path,
            line=line,
        ) from None
    module_name = f"cartesio_behaviour_{path.stem}_{abs(hash(path.resolve()))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise CartesioError("not a Python file", file=path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except CartesioError as exc:
        raise exc.located(file=path) from None
    except Exception as exc:
        line = _error_line(exc, path)
        raise CartesioError(
            f"cannot load the behaviour: {type(exc).__name__}: {exc}", file=path, line=line
        ) from None
    chosen = getattr(module, "BEHAVIOUR", None)
    if chosen is None:
        defined = [
            obj
            for obj in vars(module).values()
            if inspect.isclass(obj)
            and issubclass(obj, Behaviour)
            and obj.__module__ == module_name
            and list(obj.states)
        ]
        if len(defined) != 1:
            names = ", ".join(c.__name__ for c in defined) or "none"
            raise CartesioError(
                f"expected one Behaviour subclass (found: {names}); set BEHAVIOUR = <class>",
                file=path,
            )
        chosen = defined[0]
    if not (inspect.isclass(chosen) and issubclass(chosen, Behaviour)):
        raise CartesioError("BEHAVIOUR is not a Behaviour subclass", file=path)
    check_behaviour(chosen, where=path)
    return chosen


def _error_line(exc: Exception, path: Path) -> int | None:
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if Path(frame.filename).resolve() == path.resolve():
            return frame.lineno
    return getattr(exc, "lineno", None)
