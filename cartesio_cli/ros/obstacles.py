"""Obstacles and the collision picture over ROS 2 (``visualization_msgs/MarkerArray``).

In, ``/cartesian/obstacles``: each marker is one run-time obstacle, named by its ``ns``
(``ns_<id>`` when ``id`` is not 0). ``ADD``/``MODIFY`` adds it, or moves it when one of that
name and shape exists (a new shape replaces it); ``DELETE`` removes it; ``DELETEALL`` removes
every run-time obstacle. Shapes: ``CUBE`` (a box of ``scale``), ``SPHERE`` (equal scales:
the diameter), ``CYLINDER`` (``scale.x == scale.y`` the diameter, ``scale.z`` the length);
``header.frame_id`` empty or the world frame. Capsules and planes: the ``add_obstacle``
command (``/cartesian/command``), which takes every shape of :mod:`cartesio_cli.stack.shapes`.

Out, ``/cartesian/collision_markers`` (10 Hz, for RViz or Foxglove): the run-time obstacles
and one line per close pair, between its witness points (red at the safety distance).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future
from typing import Any

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from cartesio_cli.errors import CartesioError
from cartesio_cli.ros import names
from cartesio_cli.ros.bridge import LoopBridge
from cartesio_cli.ros.guard import describe
from cartesio_cli.runtime.commands import Command
from cartesio_cli.validation import MAX_ITEMS, quote

#: Most markers one message may carry.
MAX_MARKERS = MAX_ITEMS
_SHAPES = {Marker.CUBE: "box", Marker.SPHERE: "sphere", Marker.CYLINDER: "cylinder"}
_EQUAL = 1e-6  # m: scales that must match (a sphere's three, a cylinder's two)
OBSTACLE_COLOUR = ColorRGBA(r=0.85, g=0.25, b=0.25, a=0.45)
PAIR_COLOUR = ColorRGBA(r=1.0, g=0.8, b=0.0, a=1.0)
HELD_COLOUR = ColorRGBA(r=1.0, g=0.1, b=0.1, a=1.0)


def obstacle_name(marker: Any) -> str:
    """``ns``, or ``ns_<id>`` when ``id`` is not 0 (``marker_<id>`` without a namespace)."""
    ns = str(marker.ns) or "marker"
    return ns if marker.id == 0 and marker.ns else f"{ns}_{marker.id}"


def marker_shape(marker: Any, world: str) -> dict[str, Any]:
    """The ``add_obstacle`` shape of an ``ADD`` marker (raises :class:`CartesioError`)."""
    name = obstacle_name(marker)
    kind = _SHAPES.get(marker.type)
    if kind is None:
        raise CartesioError(
            f"marker '{name}': type {marker.type} is not an obstacle shape (CUBE, SPHERE or "
            "CYLINDER; capsules and planes through the add_obstacle command)"
        )
    if marker.header.frame_id not in ("", world):
        raise CartesioError(
            f"marker '{name}' is in frame {quote(marker.header.frame_id)}: obstacles are given "
            f"in the world frame ('{world}' or empty)"
        )
    s, p, o = marker.scale, marker.pose.position, marker.pose.orientation
    shape: dict[str, Any] = {
        "name": name,
        "type": kind,
        "pose": [p.x, p.y, p.z, o.w, o.x, o.y, o.z],
    }
    if kind == "box":
        shape["size"] = [s.x, s.y, s.z]
    elif kind == "sphere":
        if not (abs(s.x - s.y) <= _EQUAL and abs(s.x - s.z) <= _EQUAL):
            raise CartesioError(
                f"marker '{name}': a sphere needs equal scales, got {s.x, s.y, s.z}"
            )
        shape["radius"] = s.x / 2
    else:
        if not abs(s.x - s.y) <= _EQUAL:
            raise CartesioError(
                f"marker '{name}': a cylinder needs scale.x == scale.y (its diameter)"
            )
        shape["radius"], shape["length"] = s.x / 2, s.z
    return shape


def _same_shape(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return {k: v for k, v in a.items() if k != "pose"} == {
        k: v for k, v in b.items() if k != "pose"
    }


class ObstacleTopic:
    """Turns ``/cartesian/obstacles`` messages into obstacle commands, in order.

    ``known`` holds the run-time obstacles by name (with their shape): the ones this topic
    added, refreshed from the loop's safety report (:meth:`sync`) so that obstacles added by
    other faces are moved, not added twice.
    """

    def __init__(self, node: Any, bridge: LoopBridge) -> None:
        self.bridge = bridge
        self.world = names.tf_frame(names.WORLD_FRAME)
        self.known: dict[str, dict[str, Any]] = {}
        self._own: set[str] = set()  # names whose state this topic set
        self._lock = threading.Lock()
        self.subscription = node.create_subscription(
            MarkerArray, names.OBSTACLES, self.on_message, 10
        )

    def sync(self, obstacles: list[dict[str, Any]]) -> None:
        """Learn the run-time obstacles the loop reports, except those this topic decided
        itself (the report may be older than its last command)."""
        reported = {o["name"]: o for o in obstacles}
        with self._lock:
            for name in [n for n in self.known if n not in reported and n not in self._own]:
                del self.known[name]
            self.known.update({n: o for n, o in reported.items() if n not in self._own})

    def on_message(self, msg: Any) -> None:
        """Queue the commands of one MarkerArray (bad markers are reported, never raised)."""
        try:
            markers = list(msg.markers)
            if len(markers) > MAX_MARKERS:
                raise CartesioError(
                    f"at most {MAX_MARKERS} markers per message, got {len(markers)}"
                )
            for marker in markers:
                for command in self._commands(marker):
                    self._send(command)
        except Exception as exc:  # a malformed message: reported, the topic stays usable
            self.bridge.report(describe(exc))

    def _commands(self, marker: Any) -> list[Command]:
        cmd = self.bridge.command
        with self._lock:
            if marker.action == Marker.DELETEALL:
                names_, self.known = list(self.known), {}
                self._own.update(names_)
                return [cmd("remove_obstacle", name=n) for n in names_]
            name = obstacle_name(marker)
            self._own.add(name)
            if marker.action == Marker.DELETE:
                self.known.pop(name, None)
                return [cmd("remove_obstacle", name=name)]
            if marker.action != Marker.ADD:  # ADD and MODIFY are both 0
                raise CartesioError(f"marker '{name}': unknown action {marker.action}")
            shape = marker_shape(marker, self.world)
            old = self.known.get(name)
            self.known[name] = shape
            if old is None:
                return [cmd("add_obstacle", shape=shape)]
            if _same_shape(old, shape):
                return [cmd("update_obstacle", name=name, pose=shape["pose"])]
            return [cmd("remove_obstacle", name=name), cmd("add_obstacle", shape=shape)]

    def _send(self, command: Command) -> None:
        try:
            future = self.bridge.submit(command)
        except Exception as exc:
            self.bridge.report(describe(exc))
            return
        future.add_done_callback(self._done)

    def _done(self, future: Future[Any]) -> None:  # runs in the control thread: no ROS here
        error = future.exception()
        if error is not None:
            self.bridge.report(describe(error))


class SafetyPoller:
    """Asks the loop for its safety report (``get_safety``) at most every ``period`` s,
    never waiting for the answer: :attr:`latest` is the newest one received."""

    def __init__(self, bridge: LoopBridge, period: float = 0.1) -> None:
        self.bridge = bridge
        self.period = period
        self.latest: dict[str, Any] = {"status": [], "obstacles": [], "pairs": []}
        self.fresh = False  # a report arrived since the last :meth:`take`
        self._pending: Future[Any] | None = None
        self._next = 0.0

    def poll(self, now: float) -> bool:
        """Collect an arrived report and ask again when due; True if a new one arrived."""
        arrived = False
        pending = self._pending
        if pending is not None and pending.done():
            self._pending = None
            if pending.exception() is None and isinstance(pending.result(), dict):
                self.latest, arrived = pending.result(), True
        if self._pending is None and now >= self._next:
            self._next = now + self.period
            try:
                self._pending = self.bridge.submit(self.bridge.command("get_safety"))
            except CartesioError:  # a full queue: ask at the next period
                self._pending = None
        return arrived


def collision_markers(report: dict[str, Any], stamp: Any) -> Any:
    """The MarkerArray of a safety report: obstacles, then the close pairs' witness lines
    (red for a pair held at its safety distance)."""
    world = names.tf_frame(names.WORLD_FRAME)
    markers = [Marker(action=Marker.DELETEALL, ns="cartesio")]
    for i, obstacle in enumerate(report.get("obstacles", [])):
        markers.append(_obstacle_marker(obstacle, i, world, stamp))
    pairs = report.get("pairs", [])
    if pairs:
        lines = Marker(ns="cartesio/pairs", id=0, type=Marker.LINE_LIST, action=Marker.ADD)
        lines.header.frame_id, lines.header.stamp = world, stamp
        lines.pose.orientation.w = 1.0
        lines.scale.x = 0.004
        for pair in pairs:
            held = bool(pair.get("held"))
            for point in (pair["point_a"], pair["point_b"]):
                lines.points.append(Point(x=point[0], y=point[1], z=point[2]))
                lines.colors.append(HELD_COLOUR if held else PAIR_COLOUR)
        markers.append(lines)
    return MarkerArray(markers=markers)


def _obstacle_marker(obstacle: dict[str, Any], i: int, world: str, stamp: Any) -> Any:
    kind = obstacle["type"]
    x, y, z, qw, qx, qy, qz = obstacle["pose"]
    marker = Marker(ns="cartesio/obstacles", id=i, action=Marker.ADD, color=OBSTACLE_COLOUR)
    marker.header.frame_id, marker.header.stamp = world, stamp
    marker.lifetime = Duration(sec=1)
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
    o = marker.pose.orientation
    o.w, o.x, o.y, o.z = qw, qx, qy, qz
    s = marker.scale
    if kind == "box":
        marker.type = Marker.CUBE
        s.x, s.y, s.z = obstacle["size"]
    elif kind == "sphere":
        marker.type = Marker.SPHERE
        s.x = s.y = s.z = 2 * obstacle["radius"]
    elif kind == "plane":  # a large thin slab under the plane
        marker.type = Marker.CUBE
        s.x, s.y, s.z = 20.0, 20.0, 0.002
    else:  # capsule or cylinder (drawn as a cylinder with the capsule's full length)
        marker.type = Marker.CYLINDER
        s.x = s.y = 2 * obstacle["radius"]
        extra = 2 * obstacle["radius"] if kind == "capsule" else 0.0
        s.z = obstacle["length"] + extra
    if not all(math.isfinite(v) for v in (s.x, s.y, s.z)):
        raise CartesioError(f"obstacle '{obstacle['name']}' has a non-finite size")
    return marker
