"""Acceptance checks: what a state's motion must have done, measured in the simulation.

A behaviour declares them apart from its states, in a ``checks`` table (state → checks)::

    def box_height(self, robot: Robot) -> float:
        return box_bottom(robot, self.box) - self.measured["ground"]

    checks = {
        "reach_box": [AtStart("ground", box_height_now, report=False)],
        "lift_box": [AtEnd("lift (m)", box_height, at_least="min_lift")],
        "turn_waist": [Lowest("lowest box height in turn (m)", box_height, above=0.01)],
    }

The runner evaluates them only when the robot is simulated (``robot.simulation`` is not
``None``: ground truth exists), around the state's ``do_<state>``: each check starts when
the state does, may sample every tick while the state's motion runs, and gives its value when
the motion is done. Every value is kept in ``behaviour.measured`` (by quantity, for later
checks) and, unless ``report=False``, in ``behaviour.metrics`` (rounded to ``digits``). A
value out of its bounds fails the state: "<state>: lift (m) = 0.120, needs ≥ 0.15".

A *measure* is a function ``(behaviour, robot) -> value``, typically a method of the
behaviour; ``robot.simulation`` is the ground truth. A *bound* is a number, the name of one
of the behaviour's options (``"min_lift"``: overridable per run) or a function of the
behaviour.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from cartesio_cli.behave.robot import Robot
from cartesio_cli.behave.steps import BehaviourError

__all__ = [
    "AtEnd",
    "AtStart",
    "Change",
    "Check",
    "CheckError",
    "Highest",
    "Lowest",
    "Metered",
    "StateChecks",
    "Tracker",
    "Until",
    "Violation",
    "ground_truth",
    "smallest_change",
    "state_checks",
]

Measure = Callable[[Any, Robot], Any]
Bound = float | str | Callable[[Any], float]


@dataclass(frozen=True)
class Violation:
    """A measured quantity out of its bound."""

    quantity: str
    value: Any
    bound: str
    why: str | None = None

    def __str__(self) -> str:
        return f"{self.quantity} = {_show(self.value)}, needs {self.bound}" + (
            f": {self.why}" if self.why else ""
        )


class CheckError(BehaviourError):
    """Measured quantities out of their bounds (the message names each, its value and bound)."""

    def __init__(self, violations: Sequence[Violation]) -> None:
        self.violations = list(violations)
        super().__init__("; ".join(str(v) for v in self.violations))


class Tracker:
    """Smallest and largest value of a measured quantity, sampled every ``every`` ticks.

    ``measure()`` returning ``None`` is not a sample (e.g. "not in this phase"). Call
    :meth:`sample` after each tick (or pass it to ``robot.every_tick``).
    """

    def __init__(self, measure: Callable[[], Any], every: int = 1) -> None:
        if every < 1:
            raise ValueError(f"a tracker samples every >= 1 ticks, got {every}")
        self.measure = measure
        self.every = every
        self.minimum = math.inf
        self.maximum = -math.inf
        self.last: Any = None
        self.samples = 0
        self._ticks = 0

    def sample(self) -> None:
        """One tick: measure (every ``every`` ticks) and keep the extremes."""
        self._ticks += 1
        if (self._ticks - 1) % self.every:
            return
        value = self.measure()
        if value is None:
            return
        self.last = value
        self.samples += 1
        self.minimum = min(self.minimum, value)
        self.maximum = max(self.maximum, value)


@dataclass(frozen=True)
class Check:
    """A measured quantity of a state and its bounds (all optional, all must hold).

    ``at_least``/``at_most`` are inclusive, ``above``/``below`` strict, ``near`` ±
    ``tolerance``. ``why`` says what a violation means (appended to the failure message);
    ``digits`` rounds the reported value; ``report=False`` keeps the value out of the
    metrics (a reference for later checks, in ``behaviour.measured``).
    """

    quantity: str
    measure: Measure
    _: KW_ONLY
    at_least: Bound | None = None
    at_most: Bound | None = None
    above: Bound | None = None
    below: Bound | None = None
    near: Bound | None = None
    tolerance: Bound | None = None
    why: str | None = None
    digits: int = 3
    report: bool = True

    def begin(self, run: StateChecks) -> Any:
        """When the state starts: a per-run object, or ``None``."""
        return None

    def sample(self, run: StateChecks, probe: Any) -> None:
        """After each tick of the state's motion."""

    def finish(self, run: StateChecks, probe: Any) -> Any:
        """When the motion is done: the value."""
        raise NotImplementedError

    def options(self) -> list[str]:
        """Names of the behaviour's options the bounds refer to."""
        bounds = (self.at_least, self.at_most, self.above, self.below, self.near, self.tolerance)
        return [b for b in bounds if isinstance(b, str)]

    def violation(self, behaviour: Any, value: Any) -> str | None:
        """The bound ``value`` breaks (e.g. "≥ 0.15"), or ``None``."""

        def bound(b: Bound) -> float:
            if isinstance(b, str):
                return float(getattr(behaviour, b))
            return float(b(behaviour)) if callable(b) else float(b)

        if value is None or (isinstance(value, float) and math.isnan(value)):
            has_bounds = any(
                b is not None for b in (self.at_least, self.at_most, self.above, self.below)
            )
            return "a measurement (none was taken)" if has_bounds or self.near else None
        tests: list[tuple[Bound | None, Callable[[float], bool], str]] = [
            (self.at_least, lambda b: value >= b, "≥"),
            (self.at_most, lambda b: value <= b, "≤"),
            (self.above, lambda b: value > b, ">"),
            (self.below, lambda b: value < b, "<"),
        ]
        for b, holds, sign in tests:
            if b is not None and not holds(bound(b)):
                return f"{sign} {bound(b):g}"
        if self.near is not None:
            target, tolerance = bound(self.near), bound(self.tolerance or 0.0)
            if abs(value - target) > tolerance:
                return f"{target:g} ± {tolerance:g}"
        return None


@dataclass(frozen=True, kw_only=True)
class AtStart(Check):
    """The quantity when the state starts (e.g. where the box stands, for later checks)."""

    def begin(self, run: StateChecks) -> Any:
        return self.measure(run.behaviour, run.robot)

    def finish(self, run: StateChecks, probe: Any) -> Any:
        return probe


@dataclass(frozen=True, kw_only=True)
class AtEnd(Check):
    """The quantity when the state's motion is done, after ``settle`` more seconds."""

    settle: float = 0.0

    def finish(self, run: StateChecks, probe: Any) -> Any:
        if self.settle > 0:
            run.robot.wait_until(lambda: False, self.settle)
        return self.measure(run.behaviour, run.robot)


@dataclass(frozen=True, kw_only=True)
class Change(Check):
    """How much the quantity changed over the state: ``end - start``, or ``combine(start,
    end)``; with ``period`` (e.g. 360 for degrees) wrapped into ±period/2."""

    combine: Callable[[Any, Any], Any] | None = None
    period: float | None = None

    def begin(self, run: StateChecks) -> Any:
        return self.measure(run.behaviour, run.robot)

    def finish(self, run: StateChecks, probe: Any) -> Any:
        end = self.measure(run.behaviour, run.robot)
        change = end - probe if self.combine is None else self.combine(probe, end)
        if self.period is not None:
            change = (change + self.period / 2) % self.period - self.period / 2
        return change


@dataclass(frozen=True, kw_only=True)
class Lowest(Check):
    """The smallest value over the state's motion, sampled every ``every`` ticks."""

    every: int = 1

    def begin(self, run: StateChecks) -> Any:
        return Tracker(lambda: self.measure(run.behaviour, run.robot), self.every)

    def sample(self, run: StateChecks, probe: Any) -> None:
        probe.sample()

    def finish(self, run: StateChecks, probe: Any) -> Any:
        return probe.minimum if probe.samples else None


@dataclass(frozen=True, kw_only=True)
class Highest(Lowest):
    """The largest value over the state's motion, sampled every ``every`` ticks."""

    def finish(self, run: StateChecks, probe: Any) -> Any:
        return probe.maximum if probe.samples else None


@dataclass(frozen=True, kw_only=True)
class Until(Check):
    """Wait (at most ``within`` s) after the motion until the quantity is within its
    bounds; the value is the one that satisfied them (or the last one measured)."""

    within: float = 1.0

    def finish(self, run: StateChecks, probe: Any) -> Any:
        value: Any = None

        def holds() -> bool:
            nonlocal value  # the wait's condition keeps what it measured
            value = self.measure(run.behaviour, run.robot)
            return self.violation(run.behaviour, value) is None

        run.robot.wait_until(holds, self.within)
        return value

    def violation(self, behaviour: Any, value: Any) -> str | None:
        broken = super().violation(behaviour, value)
        return None if broken is None else f"{broken} within {self.within:g} s"


@dataclass(frozen=True, kw_only=True)
class Metered(Check):
    """A reading of a meter sampled every tick of the state's motion (e.g. wheel slip).

    ``measure(behaviour, robot)`` makes the meter (an object with ``sample()``) when the state
    starts; the checks of a state with the same ``measure`` share one meter. ``read(meter)``
    is the value.
    """

    read: Callable[[Any], Any]

    def begin(self, run: StateChecks) -> Any:
        if self.measure not in run.meters:
            run.meters[self.measure] = self.measure(run.behaviour, run.robot)
        return run.meters[self.measure]

    def sample(self, run: StateChecks, probe: Any) -> None:
        if run.sampled.get(id(probe)) != run.ticks:  # a shared meter samples once a tick
            run.sampled[id(probe)] = run.ticks
            probe.sample()

    def finish(self, run: StateChecks, probe: Any) -> Any:
        return self.read(probe)


def ground_truth(robot: Robot) -> Any:
    """The simulator behind ``robot``, for a measure (checks run only when there is one)."""
    sim = robot.simulation
    if sim is None:
        raise BehaviourError("this measurement needs a simulation (ground truth)")
    return sim


def smallest_change(start: Any, end: Any) -> float:
    """For :class:`Change` of several quantities: the smallest absolute change."""
    return float(np.min(np.abs(np.asarray(end) - np.asarray(start))))


@dataclass
class StateChecks:
    """The checks of one state while it runs (the runner drives it)."""

    behaviour: Any
    robot: Robot
    state: str
    checks: Sequence[Check]
    meters: dict[Any, Any] = field(default_factory=dict)
    sampled: dict[int, int] = field(default_factory=dict)
    ticks: int = 0
    _probes: list[Any] = field(default_factory=list)
    _stop: Callable[[], None] | None = None

    def begin(self) -> None:
        """The state starts: every check takes its first measurement, sampling starts."""
        self._probes = [check.begin(self) for check in self.checks]
        if self.checks:
            self._stop = self.robot.every_tick(self.tick)

    def tick(self) -> None:
        """After each control tick of the state's motion."""
        self.ticks += 1
        for check, probe in zip(self.checks, self._probes, strict=True):
            check.sample(self, probe)

    def stop(self) -> None:
        """The motion is over (done or failed): no more sampling."""
        if self._stop is not None:
            self._stop()
            self._stop = None

    def finish(self) -> None:
        """The motion is done: measure, report, raise :class:`CheckError` on a violation."""
        self.stop()
        violations = []
        for check, probe in zip(self.checks, self._probes, strict=True):
            value = check.finish(self, probe)
            self.behaviour.measured[check.quantity] = value
            if check.report:
                self.behaviour.metrics[check.quantity] = _rounded(value, check.digits)
            broken = check.violation(self.behaviour, value)
            if broken is not None:
                violations.append(Violation(check.quantity, value, broken, check.why))
        if violations:
            raise CheckError(violations)


def state_checks(cls: type, state: str) -> Sequence[Check]:
    """The checks a behaviour class declares for ``state``."""
    table: Mapping[str, Sequence[Check]] = getattr(cls, "checks", None) or {}
    return table.get(state, ())


def _rounded(value: Any, digits: int) -> Any:
    if isinstance(value, bool | int) or value is None:
        return value
    if isinstance(value, float | np.floating):
        return round(float(value), digits)
    if isinstance(value, Sequence | np.ndarray):
        return [_rounded(v, digits) for v in value]
    return value


def _show(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return f"{float(value):.4g}"
    return str(value)
