"""Commands: calls on the CartesianInterface as plain data.

Every face (ROS 2, REPL, behaviours, web page, the Python API through a runtime) turns what
it wants into a :class:`Command`. The control loop applies queued commands at the start of
a tick — never from another thread — and the recorder stores them, so a run can be replayed
by re-issuing them at the same ticks.

Arguments are JSON-friendly: a pose is ``{"position": [x, y, z], "quaternion": [x, y, z, w]}``
(the quaternion must be unit), a twist a list of 6 numbers.
"""

from __future__ import annotations

import inspect
import json
import queue
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.interface import task_api
from cartesio_cli.interface.handles import (
    CONTROL_MODES,
    LAMBDA_MAX,
    LIMIT_RANGES,
    MAX_WEIGHT,
)
from cartesio_cli.stack.loader import load_problem
from cartesio_cli.stack.shapes import checked_pose, checked_shape, obstacle_from_dict


@dataclass(frozen=True)
class Arg:
    """One argument of a command: its rule (raises :class:`CartesioError`) and whether it
    must be given."""

    rule: Callable[[Any, str], Any]
    required: bool = True


def _optional(rule: Callable[[Any, str], Any]) -> Arg:
    return Arg(lambda v, w: None if v is None else rule(v, w), required=False)


def _waypoints(value: Any, what: str) -> None:
    items = rules.sequence(value, what, 1, rules.MAX_ITEMS)
    previous = 0.0
    for i, item in enumerate(items):
        pair = rules.sequence(item, f"waypoint {i}", 2, 2)
        t = rules.number(pair[0], f"waypoint {i} time", 0.0, rules.MAX_WAYPOINT_TIME, low_open=True)
        if t <= previous:
            raise CartesioError(
                f"waypoint {i} time {t:g} s is not after the previous ({previous:g} s)"
            )
        previous = t
        rules.pose(pair[1], f"waypoint {i} pose")


def _weight(value: Any, what: str) -> None:
    if isinstance(value, list | tuple | np.ndarray):
        for i, w in enumerate(rules.sequence(value, what, 1, rules.MAX_ITEMS)):
            rules.number(w, f"{what}[{i}]", 0.0, MAX_WEIGHT)
    else:
        rules.number(value, what, 0.0, MAX_WEIGHT)


def _posture(value: Any, what: str) -> None:
    for joint, position in rules.mapping(value, what).items():
        rules.name(joint, "a joint name")
        rules.number(
            position,
            f"joint '{rules.quote(joint)[1:-1]}' position",
            -rules.MAX_COORDINATE,
            rules.MAX_COORDINATE,
        )


def _limits(kind: str) -> dict[str, Callable[[Any, str], Any]]:
    (lo_lin, hi_lin), (lo_ang, hi_ang) = LIMIT_RANGES[kind]
    return {
        "linear": lambda v, w: rules.number(v, f"linear {kind} limit", lo_lin, hi_lin),
        "angular": lambda v, w: rules.number(v, f"angular {kind} limit", lo_ang, hi_ang),
    }


_NAME = Arg(lambda v, w: rules.name(v, w))
_BOOL = Arg(lambda v, w: rules.boolean(v, w))

#: The rule of each task-command argument, by parameter name (``method.parameter`` where one
#: name means different things in different commands).
ARGUMENT_RULES: dict[str, Callable[[Any, str], Any]] = {
    "pose": lambda v, w: rules.pose(v, w),
    "waypoints": _waypoints,
    "incremental": rules.boolean,
    "twist": lambda v, w: rules.vector(v, w, 6, rules.MAX_TWIST),
    "frame": rules.name,
    "base_link": lambda v, w: rules.name(v, w),
    "mode": lambda v, w: rules.choice(v, "control mode", CONTROL_MODES),
    "active": lambda v, w: rules.boolean(v, w),
    "set_lambda.value": lambda v, w: rules.number(v, "lambda", 0.0, LAMBDA_MAX),
    "weight": _weight,
    "position": lambda v, w: rules.vector(v, w, 3),
    "posture": _posture,
    "wrench": lambda v, w: rules.vector(v, w, 6, rules.MAX_FORCE_REFERENCE),
    **{
        f"set_{kind}_limits.{key}": rule
        for kind in LIMIT_RANGES
        for key, rule in _limits(kind).items()
    },
}


def _task_methods() -> dict[str, dict[str, Arg]]:
    """The task commands of :mod:`~cartesio_cli.interface.task_api`, each argument with its
    rule (an argument with a default is optional)."""
    table: dict[str, dict[str, Arg]] = {}
    for method, signature in task_api.commands().items():
        table[method] = {}
        for name, default in task_api.parameters(signature):
            rule = ARGUMENT_RULES.get(f"{method}.{name}") or ARGUMENT_RULES[name]
            table[method][name] = (
                Arg(rule) if default is inspect.Parameter.empty else _optional(rule)
            )
    return table


#: The commands, by target: per task (the task API's commands) or global; each argument with
#: its rule. Checked in the submitting thread (:meth:`Command.validate`), so a malformed
#: command never reaches the control loop.
TASK_METHODS: dict[str, dict[str, Arg]] = _task_methods()
GLOBAL_METHODS: dict[str, dict[str, Arg]] = {
    "reset": {},
    # stack: a stack file path (default: the running controller's stack)
    "load_controller": {"name": _NAME, "stack": _optional(lambda v, w: rules.name(v, w, 4096))},
    "set_module": {"name": _NAME, "enabled": _BOOL},
    # A contact of the acceleration controller released (a foot lifted) or made again.
    "set_contact": {"link": _NAME, "active": _BOOL},
    # A behaviour's state machine changed state (for the recording; the robot is untouched).
    "record_transition": {"machine": _NAME, "source": _NAME, "target": _NAME, "event": _NAME},
    # Run-time obstacles (cartesio_cli.stack.shapes: one shape format everywhere).
    "add_obstacle": {"shape": Arg(checked_shape)},
    "update_obstacle": {"name": _NAME, "pose": Arg(checked_pose)},
    "remove_obstacle": {"name": _NAME},
    # What the safety rules do, the obstacles and the closest pairs (read only).
    "get_safety": {},
}
#: Global commands that only read: not recorded, not replayed.
QUERIES = frozenset({"get_safety"})


def pose_to_dict(pose: pin.SE3) -> dict[str, list[float]]:
    """``{"position": [...], "quaternion": [x, y, z, w]}`` for a pose."""
    q = pin.Quaternion(pose.rotation)
    return {"position": pose.translation.tolist(), "quaternion": [q.x, q.y, q.z, q.w]}


def pose_from_dict(data: Any, task: str) -> pin.SE3:
    """The inverse of :func:`pose_to_dict`, validating shape, finiteness and unit norm."""
    return rules.se3_from_dict(data, task=task)


@dataclass(frozen=True)
class Command:
    """One call: ``method`` on task ``task`` (or globally when ``task`` is None)."""

    method: str
    task: str | None = None
    args: dict[str, Any] = field(default_factory=dict)
    source: str = "api"

    def validate(self) -> None:
        """Check the method, the argument names and every value against its rule.

        Only what needs the robot (link names, joint limits, how far a target is) is left for
        the handle, when the command is applied.
        """
        table = GLOBAL_METHODS if self.task is None else TASK_METHODS
        kind = "global" if self.task is None else "task"
        if not isinstance(self.method, str) or self.method not in table:
            method = self.method if isinstance(self.method, str) else ""
            raise CartesioError(
                f"unknown {kind} command {rules.quote(self.method)}",
                task=self._task_name(),
                suggestions=close_matches(method, table),
            )
        if self.task is not None:
            rules.name(self.task, "a task name")
        schema = table[self.method]
        if not isinstance(self.args, dict):
            raise CartesioError(f"command '{self.method}': its arguments must be a mapping")
        unknown = [k for k in self.args if k not in schema]
        if unknown:
            raise CartesioError(
                f"command '{self.method}' takes {list(schema) or 'no arguments'}, "
                f"not {rules.quote(unknown)}",
                task=self.task,
            )
        for key, arg in schema.items():
            if key not in self.args:
                if arg.required:
                    raise CartesioError(
                        f"command '{self.method}' needs '{key}'", task=self.task, key=key
                    )
                continue
            try:
                arg.rule(self.args[key], key)
            except CartesioError as exc:
                raise CartesioError(exc.message, task=self.task, key=key) from None

    def _task_name(self) -> str | None:
        return self.task if isinstance(self.task, str) and self.task.isprintable() else None

    def prepare(self) -> dict[str, Any]:
        """The arguments as the handle takes them: poses decoded, a stack file loaded.

        A pure function of the command (so a replay prepares the same), done by whoever
        submits it: the slow parts (decoding hundreds of waypoints, reading and checking a
        stack file) never run on the control thread. Call it after :meth:`validate` (poses
        are not checked again).
        """
        task = self.task or ""
        args = dict(self.args)
        if "pose" in args and self.task is not None:  # a global one is a scene pose
            args["pose"] = _checked_pose(args["pose"])
        if "waypoints" in args:
            args["waypoints"] = [
                (float(t), _checked_pose(p)) for t, p in _pairs(args["waypoints"], task)
            ]
        if "twist" in args:
            args["twist"] = np.asarray(args["twist"], dtype=float)
        if self.method == "load_controller":
            args["stack"] = load_problem(args["stack"]) if args.get("stack") else None
        if self.method == "add_obstacle":
            args["shape"] = obstacle_from_dict(args["shape"], "shape", unit=True)
        return args

    def to_json(self) -> str:
        """A compact JSON line (for recordings)."""
        return json.dumps(asdict(self), separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> Command:
        """Parse :meth:`to_json` output."""
        data = json.loads(text)
        return cls(
            data["method"], data.get("task"), data.get("args", {}), data.get("source", "api")
        )


def command_from_call(
    task: str, method: str, *args: Any, source: str = "api", **kwargs: Any
) -> Command:
    """The :class:`Command` for ``handle.method(*args, **kwargs)`` (poses encoded as dicts)."""
    names = TASK_METHODS.get(method)
    if names is None:
        raise CartesioError(f"'{method}' is not a task command", task=task)
    if len(args) > len(names):
        raise CartesioError(f"{method} takes at most {len(names)} arguments", task=task)
    values = dict(zip(names, args, strict=False)) | kwargs
    if isinstance(values.get("pose"), pin.SE3):
        values["pose"] = pose_to_dict(values["pose"])
    if "waypoints" in values:
        values["waypoints"] = [
            [float(t), pose_to_dict(p) if isinstance(p, pin.SE3) else p]
            for t, p in values["waypoints"]
        ]
    for key in ("twist", "position", "weight"):
        if key in values and np.ndim(values[key]) > 0:
            values[key] = [float(x) for x in np.asarray(values[key], dtype=float)]
    return Command(method, task, values, source)


def _checked_pose(data: Any) -> pin.SE3:
    """The pose of a ``{"position", "quaternion"}`` mapping that :meth:`Command.validate`
    already checked (the same SE3 as :func:`pose_from_dict`, without checking it twice)."""
    position = np.asarray(data["position"], dtype=float)
    quaternion = np.asarray(data["quaternion"], dtype=float)
    return pin.SE3(rules.rotation_of(quaternion), position)


def _pairs(waypoints: Any, task: str) -> list[tuple[Any, Any]]:
    if not isinstance(waypoints, list) or not all(
        isinstance(w, list | tuple) and len(w) == 2 for w in waypoints
    ):
        raise CartesioError("waypoints must be a list of [time, pose]", task=task)
    return [(w[0], w[1]) for w in waypoints]


@dataclass(frozen=True)
class Queued:
    """A command waiting for the loop, its future and its prepared arguments."""

    command: Command
    future: Future[Any]
    prepared: dict[str, Any]


class CommandQueue:
    """Bounded, thread-safe hand-off of commands to the control loop.

    :meth:`submit` returns a :class:`~concurrent.futures.Future` that the loop completes
    with the call's result or its :class:`CartesioError` once the command was applied.
    """

    def __init__(self, maxsize: int = 1024) -> None:
        self._queue: queue.Queue[Queued] = queue.Queue(maxsize)

    def submit(self, command: Command) -> Future[Any]:
        """Queue a command, validated and prepared now; raises if it is malformed, or if the
        queue is full."""
        command.validate()
        prepared = command.prepare()
        future: Future[Any] = Future()
        try:
            self._queue.put_nowait(Queued(command, future, prepared))
        except queue.Full:
            raise CartesioError("the controller's command queue is full: retry later") from None
        return future

    def drain(self, limit: int = 256) -> list[Queued]:
        """Every queued command (at most ``limit``), oldest first, without blocking."""
        items: list[Queued] = []
        while len(items) < limit:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return items
