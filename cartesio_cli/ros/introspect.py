"""Generic ROS 2 introspection for ``cartesio ros``: types by name, messages <-> plain data.

There is no ``ros2`` command among the wheels (nor ``rosidl_runtime_py``), so this is the
small part of it the CLI needs: look a type up by its name, turn any message into dicts and
lists (for YAML/JSON output), build a request from a dict, and list the graph.
"""

from __future__ import annotations

import array
import importlib
import re
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cartesio_cli.errors import CartesioError

_NESTED = re.compile(r"^(?:sequence<)?([a-z][a-z0-9_]*)/([A-Za-z0-9_]+)(?:,\s*\d+)?>?(?:\[\d*\])?$")
_ACTION_PART = re.compile(r"^(.*)/_action/(send_goal|get_result|cancel_goal|feedback|status)$")


def interface_class(type_name: str) -> Any:
    """``pkg/msg/Name`` (or ``pkg/srv/...``, ``pkg/action/...``) -> the Python class."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv", "action"):
        raise CartesioError(f"'{type_name}' is not a ROS 2 interface type (pkg/msg/Name)")
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError):
        raise CartesioError(
            f"interface type '{type_name}' is not installed in this environment"
        ) from None


def to_data(value: Any) -> Any:
    """A message (or field value) as plain dicts, lists and scalars."""
    if hasattr(type(value), "get_fields_and_field_types"):
        return {name: to_data(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, array.array | np.ndarray):
        return [x.item() if isinstance(x, np.generic) else x for x in value]
    if isinstance(value, list | tuple):
        return [to_data(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _nested_class(field_type: str) -> Any | None:
    match = _NESTED.match(field_type)
    if match is None:
        return None
    return interface_class(f"{match.group(1)}/msg/{match.group(2)}")


def from_data(cls: Any, data: Any) -> Any:
    """Build a message of class ``cls`` from a dict (missing fields keep their defaults)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise CartesioError(f"{cls.__name__}: expected a mapping of fields, got {data!r}")
    fields = cls.get_fields_and_field_types()
    msg = cls()
    for key, value in data.items():
        if key not in fields:
            raise CartesioError(
                f"{cls.__name__} has no field '{key}' (fields: {', '.join(fields)})"
            )
        nested = _nested_class(fields[key])
        if nested is not None:
            is_list = fields[key].startswith("sequence<") or fields[key].endswith("]")
            if is_list:
                if not isinstance(value, list):
                    raise CartesioError(f"{cls.__name__}.{key}: expected a list")
                value = [from_data(nested, v) for v in value]
            else:
                value = from_data(nested, value)
        elif fields[key] in ("double", "float") and isinstance(value, int):
            value = float(value)
        elif fields[key].startswith("sequence<double") or fields[key].startswith("double["):
            value = [float(v) for v in value]
        try:
            setattr(msg, key, value)
        except (AssertionError, TypeError, ValueError) as exc:
            raise CartesioError(f"{cls.__name__}.{key}: {exc or 'invalid value'}") from None
    return msg


@dataclass
class Graph:
    """What is on the ROS graph: names with their types."""

    nodes: list[str] = field(default_factory=list)
    topics: dict[str, list[str]] = field(default_factory=dict)
    services: dict[str, list[str]] = field(default_factory=dict)
    actions: dict[str, str] = field(default_factory=dict)


def read_graph(node: Any) -> Graph:
    """The graph as seen by ``node`` now (action internals grouped as actions)."""
    graph = Graph()
    graph.nodes = sorted(
        f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()
    )
    for name, types in node.get_topic_names_and_types():
        match = _ACTION_PART.match(name)
        if match:
            if match.group(2) == "feedback":
                graph.actions[match.group(1)] = types[0].replace("_FeedbackMessage", "")
            continue
        graph.topics[name] = list(types)
    for name, types in node.get_service_names_and_types():
        match = _ACTION_PART.match(name)
        if match:
            if match.group(1) not in graph.actions and match.group(2) == "send_goal":
                graph.actions[match.group(1)] = types[0].replace("_SendGoal", "")
            continue
        graph.services[name] = list(types)
    return graph


def wait_for_graph(node: Any, settle: float, timeout: float) -> Graph:
    """Poll the graph until another node is seen and nothing new appeared for ``settle`` s
    (discovery is incremental), or until ``timeout``."""
    own = f"{node.get_namespace().rstrip('/')}/{node.get_name()}"
    deadline = time.monotonic() + timeout
    graph = read_graph(node)
    size, stable_since = -1, time.monotonic()
    while time.monotonic() < deadline:
        graph = read_graph(node)
        now_size = len(graph.topics) + len(graph.services) + len(graph.nodes)
        others = [n for n in graph.nodes if n != own]
        if now_size != size:
            size, stable_since = now_size, time.monotonic()
        elif others and time.monotonic() - stable_since >= settle:
            break
        time.sleep(0.05)
    graph.nodes = [n for n in graph.nodes if n != own]
    graph.services = {k: v for k, v in graph.services.items() if not k.startswith(own + "/")}
    return graph


def wait_for_type(node: Any, name: str, services: bool, timeout: float) -> str:
    """The type of a topic (or service) once discovered; a clear error after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        listing = (
            node.get_service_names_and_types() if services else node.get_topic_names_and_types()
        )
        for found, types in listing:
            if found == name and types:
                return str(types[0])
        if time.monotonic() > deadline:
            kind = "service" if services else "topic"
            raise CartesioError(f"no {kind} '{name}' found within {timeout:g} s")
        time.sleep(0.05)
