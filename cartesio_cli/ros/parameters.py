"""Task properties as ROS 2 parameters of the server node: ``<task>.<property>``.

``active`` (bool), ``lambda`` (double >= 0), ``weight`` (double array: one value, or one per
row), and for reference tasks ``control_mode`` (string), for Cartesian tasks ``base_link``.
Setting one (standard parameter services, ``ros2 param set`` elsewhere) submits the matching
command and succeeds only if the loop accepted it. Changes made another way (a service, the
command API, ``load_controller``) flow back into the parameters from the snapshots.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

from cartesio_cli.interface.handles import LAMBDA_MAX
from cartesio_cli.ros.bridge import LoopBridge
from cartesio_cli.ros.guard import describe
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.snapshot import TaskSnapshot
from cartesio_cli.stack.registry import Reference
from cartesio_cli.validation import safe_text

Read = Callable[[TaskSnapshot], Any]

# property -> (parameter type, value from a snapshot, description)
_SPECS: dict[str, tuple[Parameter.Type, Read, str]] = {
    "active": (Parameter.Type.BOOL, lambda t: bool(t.active), "whether the task is in the stack"),
    "lambda": (
        Parameter.Type.DOUBLE,
        lambda t: float(t.lambda_),
        "task gain: fraction of the error corrected per control period",
    ),
    "weight": (
        Parameter.Type.DOUBLE_ARRAY,
        lambda t: [float(w) for w in t.weight],
        "soft-priority weight: one value for every row, or one per row",
    ),
    "control_mode": (
        Parameter.Type.STRING,
        lambda t: t.control_mode,
        "position | velocity | disabled",
    ),
    "base_link": (Parameter.Type.STRING, lambda t: t.base_link, "the frame the task is in"),
}


def task_properties(task: TaskSnapshot) -> tuple[str, ...]:
    """The properties a task of this kind exposes."""
    props = ["active", "lambda", "weight"]
    if task.reference_kind.moves_in_space:
        props.append("control_mode")
    if task.reference_kind is Reference.POSE:
        props.append("base_link")
    return tuple(props)


def command_for(task: str, prop: str, value: Any, source: str) -> Command:
    """The command that sets one property (its values checked by the command's rules)."""
    if prop == "active":
        return Command("set_active", task, {"active": value}, source)
    if prop == "lambda":
        return Command("set_lambda", task, {"value": value}, source)
    if prop == "weight":
        weights = list(value)
        weight: Any = weights[0] if len(weights) == 1 else weights
        return Command("set_weight", task, {"weight": weight}, source)
    if prop == "control_mode":
        return Command("set_control_mode", task, {"mode": value}, source)
    return Command("set_base_link", task, {"base_link": value}, source)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    if isinstance(a, list | tuple) or isinstance(b, list | tuple):
        a_arr, b_arr = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if a_arr.size == 1 and b_arr.size > 1:  # a scalar weight stands for every row
            a_arr = np.full(b_arr.shape, float(a_arr.ravel()[0]))
        return a_arr.shape == b_arr.shape and bool(np.allclose(a_arr, b_arr, atol=1e-15))
    return bool(a == b)


class TaskParameters:
    """Declares the parameters, applies sets through the loop, and mirrors the snapshots."""

    def __init__(self, node: Any, bridge: LoopBridge) -> None:
        self.node = node
        self.bridge = bridge
        self._syncing = False
        self._names: dict[str, tuple[str, str]] = {}  # parameter -> (task, property)
        for task in bridge.latest.tasks.values():
            for prop in task_properties(task):
                kind, read, text = _SPECS[prop]
                name = f"{task.name}.{prop}"
                descriptor = ParameterDescriptor(name=name, type=int(kind), description=text)
                if prop == "lambda":
                    descriptor.floating_point_range = [
                        FloatingPointRange(from_value=0.0, to_value=LAMBDA_MAX, step=0.0)
                    ]
                node.declare_parameter(name, read(task), descriptor)
                self._names[name] = (task.name, prop)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        if self._syncing:
            return SetParametersResult(successful=True)
        for parameter in parameters:
            owner = self._names.get(parameter.name)
            if owner is None:
                continue  # not ours (e.g. use_sim_time)
            task, prop = owner
            try:
                command = command_for(task, prop, parameter.value, self.bridge.source)
            except Exception as exc:  # a value of the wrong shape: refused, named
                reason = f"parameter '{parameter.name}': {describe(exc)}"
                return SetParametersResult(successful=False, reason=safe_text(reason))
            result = self.bridge.call(command)
            if not result.success:
                return SetParametersResult(successful=False, reason=safe_text(result.message))
        return SetParametersResult(successful=True)

    def sync(self) -> None:
        """Mirror the latest snapshot into the parameters (executor thread)."""
        tasks = self.bridge.latest.tasks
        changed: list[Parameter[Any]] = []
        for name, (task, prop) in self._names.items():
            state = tasks.get(task)
            if state is None:
                continue
            value = _SPECS[prop][1](state)
            if not _same(self.node.get_parameter(name).value, value):
                changed.append(Parameter(name, _SPECS[prop][0], value))
        if changed:
            self._syncing = True
            try:
                self.node.set_parameters(changed)
            finally:
                self._syncing = False
