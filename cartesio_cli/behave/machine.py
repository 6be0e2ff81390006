"""``Behaviour``: a state machine (python-statemachine) whose states do robot work.

A behaviour is a class with ``State``\\ s, events between them, and one ``do_<state>``
method per non-final state. The runner enters the initial state, calls its method with the
:class:`~cartesio_cli.behave.robot.Robot`, and sends the event the method returns (``None``
means :attr:`Behaviour.success_event`); if the method raises (a step failed, a timeout, any
error) it sends :attr:`Behaviour.failure_event`, which every non-final state must have, to
a failure state. The behaviour ends in a final state::

    class Wave(Behaviour):
        stack = "../stacks/panda.yaml"        # what `cartesio behave` runs it on

        raise_hand = State(initial=True)
        done = State(final=True)
        failed = State(final=True)

        succeeded = raise_hand.to(done)
        aborted = failed.from_.any()

        def do_raise_hand(self, robot: Robot) -> None:
            ee = robot.task("EndEffector")
            reach_pose(robot, ee, up(ee.get_pose_reference()[0]), duration=2.0)

What a state's motion must achieve physically is declared apart, in the ``checks`` table
(see :mod:`cartesio_cli.behave.checks`); the runner measures it when the robot is simulated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from statemachine import State, StateMachine

from cartesio_cli.behave.checks import Check
from cartesio_cli.errors import CartesioError

__all__ = ["Behaviour", "State", "check_behaviour"]


class Behaviour(StateMachine):
    """Base class of behaviours (see the module docstring for the conventions)."""

    stack: ClassVar[str | None] = None
    """Stack file the behaviour runs on in-process, relative to the behaviour's file."""
    rate: ClassVar[float] = 1000.0
    """Control rate (Hz) for in-process runs."""
    budget: ClassVar[float] = 300.0
    """Longest the whole behaviour may take (s of control time; wall-clock remotely)."""
    success_event: ClassVar[str] = "succeeded"
    failure_event: ClassVar[str] = "aborted"
    failure_states: ClassVar[tuple[str, ...]] = ("failed",)
    checks: ClassVar[Mapping[str, Sequence[Check]]] = {}
    """Acceptance checks per state, measured when the robot is simulated
    (:mod:`cartesio_cli.behave.checks`)."""

    def __init__(self, **options: Any) -> None:
        #: Numbers worth reporting at the end (the runner prints them).
        self.metrics: dict[str, Any] = {}
        #: Every quantity the checks measured so far, by name, unrounded.
        self.measured: dict[str, Any] = {}
        #: The reason of the failure, once the behaviour took its failure transition.
        self.failure: str | None = None
        for key, value in options.items():
            default = getattr(type(self), key, None)
            if (
                default is None
                or key.startswith("_")
                or key == "checks"
                or callable(default)
                or isinstance(default, State)
            ):
                raise CartesioError(f"{type(self).__name__} has no option '{key}'")
            setattr(self, key, value)
        super().__init__()

    @property
    def active_state(self) -> State:
        """The current state (behaviours are flat: exactly one is active)."""
        return next(iter(self.configuration))

    @property
    def state_id(self) -> str:
        """Id of the current state."""
        return str(self.active_state.id)

    @property
    def finished(self) -> bool:
        """Whether a final state was reached."""
        return bool(self.active_state.final)

    @property
    def is_success(self) -> bool:
        """Whether the behaviour ended in a final state that is not a failure state."""
        return self.finished and self.state_id not in self.failure_states


def check_behaviour(cls: type[Behaviour], where: object = None) -> None:
    """Check the conventions; raise :class:`CartesioError` naming what is missing."""
    name = cls.__name__
    states = list(cls.states)
    if not states:
        raise CartesioError(f"behaviour {name} has no states", file=where)  # type: ignore[arg-type]
    finals = [s for s in states if s.final]
    failures = [s for s in finals if s.id in cls.failure_states]
    if not failures:
        raise CartesioError(
            f"behaviour {name} needs a final failure state named one of "
            f"{list(cls.failure_states)} (e.g. failed = State(final=True))",
            file=where,  # type: ignore[arg-type]
        )
    if len(failures) == len(finals):
        raise CartesioError(f"behaviour {name} has no final success state", file=where)  # type: ignore[arg-type]
    for state in states:
        if state.final:
            continue
        aborts = [t for t in state.transitions if t.match(cls.failure_event)]
        if not any(t.target is not None and t.target.id in cls.failure_states for t in aborts):
            raise CartesioError(
                f"behaviour {name}: state '{state.id}' has no '{cls.failure_event}' "
                f"transition to a failure state (add e.g. "
                f"{cls.failure_event} = failed.from_.any())",
                file=where,  # type: ignore[arg-type]
            )
        if not callable(getattr(cls, f"do_{state.id}", None)):
            raise CartesioError(
                f"behaviour {name}: state '{state.id}' has no do_{state.id}(self, robot) method",
                file=where,  # type: ignore[arg-type]
            )
    _check_checks(cls, where)


def _check_checks(cls: type[Behaviour], where: object) -> None:
    """The ``checks`` table: known states, lists of checks, bounds naming numeric options."""

    def invalid(message: str) -> CartesioError:
        return CartesioError(f"behaviour {cls.__name__}: {message}", file=where)  # type: ignore[arg-type]

    table: Any = cls.checks
    if not isinstance(table, Mapping):
        raise invalid("checks must map state names to lists of checks")
    working = [s.id for s in cls.states if not s.final]
    for state, checks in table.items():
        if state not in working:
            raise invalid(
                f"checks for '{state}', which is not a non-final state "
                f"(states: {', '.join(working)})"
            )
        if isinstance(checks, str | Check) or not isinstance(checks, Sequence):
            raise invalid(f"checks['{state}'] must be a list of checks")
        for check in checks:
            if not isinstance(check, Check):
                raise invalid(f"checks['{state}'] has {check!r}, not a check")
            for option in check.options():
                if not isinstance(getattr(cls, option, None), int | float):
                    raise invalid(
                        f"check '{check.quantity}' of '{state}' is bounded by '{option}', "
                        "which is not a numeric option of the behaviour"
                    )
