"""Environment shapes: the obstacles collision avoidance keeps the robot away from.

One format everywhere — a collision item's ``environment:`` list in a stack, and the
``add_obstacle`` command of the API, the REPL and ROS 2::

    {name: ball, type: sphere, radius: 0.05, pose: [0.5, 0.0, 0.3]}
    {name: post, type: capsule, radius: 0.03, length: 0.4, pose: [0.4, 0.2, 0.2]}
    {name: wall, type: box, size: [0.02, 1.0, 1.0], pose: [0.7, 0, 0.5, 0, 0, 0.3]}
    {name: floor, type: plane, pose: [0, 0, 0]}        # the half-space below local z

``pose`` is a scene pose (:func:`~cartesio_cli.stack.scene.parse_pose`): ``[x, y, z]``, with
roll, pitch, yaw, or with a ``[qw, qx, qy, qz]`` quaternion. Cylinders and capsules lie
along their local z axis, centred. Sizes are full extents in metres.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import Obstacle
from cartesio_cli.stack.scene import Quat, checked_keys, numbers, parse_pose

SHAPE_TYPES = ("box", "sphere", "capsule", "cylinder", "plane")
SHAPE_KEYS = ("name", "type", "size", "radius", "length", "pose")
#: Largest extent or radius of a shape (m): beyond, a unit mistake more likely than a need.
MAX_EXTENT = 100.0
#: Most obstacles added at run time: each adds pairs to every collision item's query, and a
#: simulator keeps a slot for each.
MAX_RUNTIME_OBSTACLES = 16
#: What each type needs besides its pose.
_NEEDS = {"box": ("size",), "sphere": ("radius",), "plane": ()}


def rotation_of(quat: Quat) -> tuple[tuple[float, ...], ...]:
    """The rotation matrix (rows) of a w-first quaternion."""
    w, x, y, z = quat
    matrix = pin.Quaternion(w, x, y, z).toRotationMatrix()
    return tuple(tuple(float(v) for v in row) for row in matrix)


def obstacle_from_dict(value: Any, what: str, unit: bool = False) -> Obstacle:
    """One shape ``{name, type, size | radius [, length], pose}`` (see the module doc).

    ``what`` names the entry in messages until its name is known; with ``unit`` a pose
    quaternion must be unit (run-time input).
    """
    m = rules.mapping(value, what)
    if "name" not in m:
        raise CartesioError(f"{what} needs a 'name', got {rules.quote(value)}")
    name = rules.name(m["name"], f"{what} name")
    shape = f"shape {rules.quote(name)}"
    checked_keys(m, shape, SHAPE_KEYS)
    kind = rules.choice(m.get("type"), f"{shape} type", SHAPE_TYPES)
    needs = _NEEDS.get(kind, ("radius", "length"))
    for key in SHAPE_KEYS[2:5]:
        if key in m and key not in needs:
            raise CartesioError(f"{shape}: a {kind} takes no '{key}'")
        if key not in m and key in needs:
            raise CartesioError(f"{shape}: a {kind} needs '{key}'")
    size: tuple[float, ...] = (0.0, 0.0, 0.0)
    if "size" in m:
        size = numbers(m["size"], f"{shape} size", (3,), 0.0, MAX_EXTENT, low_open=True)
    radius = rules.positive(m["radius"], f"{shape} radius", MAX_EXTENT) if "radius" in m else 0.0
    length = rules.positive(m["length"], f"{shape} length", MAX_EXTENT) if "length" in m else 0.0
    position, quat = parse_pose(m.get("pose", [0.0, 0.0, 0.0]), f"{shape} pose", unit)
    return Obstacle(name, kind, position, rotation_of(quat), size, radius, length)


def obstacle_to_dict(obstacle: Obstacle) -> dict[str, Any]:
    """The inverse of :func:`obstacle_from_dict` (JSON-friendly; the pose with a quaternion)."""
    quat = pin.Quaternion(np.asarray(obstacle.rotation, dtype=float))
    data: dict[str, Any] = {
        "name": obstacle.name,
        "type": obstacle.kind,
        "pose": [*map(float, obstacle.position), quat.w, quat.x, quat.y, quat.z],
    }
    needs = _NEEDS.get(obstacle.kind, ("radius", "length"))
    for key in needs:
        value = getattr(obstacle, key)
        data[key] = [float(v) for v in value] if key == "size" else float(value)
    return data


def moved(obstacle: Obstacle, pose: Any, what: str) -> Obstacle:
    """The same shape at a new (run-time, so unit-quaternion) scene ``pose``."""
    position, quat = parse_pose(pose, what, unit=True)
    return replace(obstacle, position=position, rotation=rotation_of(quat))


def checked_shape(value: Any, what: str) -> None:
    """Raise :class:`CartesioError` if ``value`` is not a valid run-time shape (a rule)."""
    obstacle_from_dict(value, what, unit=True)


def checked_pose(value: Any, what: str) -> None:
    """Raise :class:`CartesioError` if ``value`` is not a valid run-time scene pose."""
    parse_pose(value, what, unit=True)
