"""Scene objects: the boxes and tables of a ``scene:`` list (robot file or stack).

Pure data and validation, no simulator: the MuJoCo backend turns them into bodies, a
behaviour reads their declared pose and size, collision avoidance can read the same objects.
A malformed entry raises :class:`~cartesio_cli.errors.CartesioError` naming the object and
the key (``scene object 'cube' size[2] must be a finite number in (0, 1000], got 0``); the
caller adds the file.

The helpers :func:`checked_keys` and :func:`numbers` are shared with the MuJoCo options
parser (:mod:`cartesio_cli.backends.mujoco_options`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from cartesio_cli.errors import CartesioError
from cartesio_cli.validation import (  # checked_keys, numbers, rpy_to_quat: re-exported
    UNIT_TOLERANCE,
    boolean,
    checked_keys,
    choice,
    mapping,
    number,
    numbers,
    positive,
    quote,
    rpy_to_quat,
    sequence,
)
from cartesio_cli.validation import name as checked_name

__all__ = [
    "OBJECT_TYPES",
    "SceneObject",
    "checked_keys",
    "numbers",
    "parse_pose",
    "rpy_to_quat",
    "scene_objects_from_list",
]

OBJECT_TYPES = ("box", "table")
OBJECT_KEYS = ("name", "type", "size", "mass", "friction", "pose", "fixed", "rgba")

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def parse_pose(value: object, what: str, unit: bool = False) -> tuple[Vec3, Quat]:
    """``[x, y, z]``, ``[x, y, z, roll, pitch, yaw]`` or ``[x, y, z, qw, qx, qy, qz]``.

    A quaternion is normalised; with ``unit`` it must already be unit (norm within
    :data:`~cartesio_cli.validation.UNIT_TOLERANCE` of 1: run-time input, where a
    non-unit one is more likely a mistake than a shorthand).
    """
    v = numbers(value, what, (3, 6, 7))
    if len(v) == 6:
        quat = rpy_to_quat(v[3], v[4], v[5])
    elif len(v) == 7:
        norm = math.sqrt(sum(q * q for q in v[3:]))
        if norm < 1e-9:
            raise CartesioError(f"{what} must end with a non-zero quaternion, got {quote(value)}")
        if unit and abs(norm - 1.0) > UNIT_TOLERANCE:
            raise CartesioError(
                f"{what} must end with a unit quaternion [qw, qx, qy, qz], got {quote(value)} "
                f"(norm {norm:.4g})"
            )
        quat = (v[3] / norm, v[4] / norm, v[5] / norm, v[6] / norm)
    else:
        quat = (1.0, 0.0, 0.0, 0.0)
    return (v[0], v[1], v[2]), quat


@dataclass(frozen=True)
class SceneObject:
    """A box or a table of the scene.

    ``size`` is the full extent ``[x, y, z]`` in metres (for a table: length, width and height
    of the top surface). ``pos``/``quat`` (w-first) place the box centre, or for a table the
    floor point under the centre of its top. ``fixed`` objects are welded to the world,
    the others move freely (in MuJoCo: a free joint named like the object).
    """

    name: str
    kind: str = "box"
    size: Vec3 = (0.1, 0.1, 0.1)
    mass: float = 1.0
    friction: float = 1.0
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    fixed: bool = False
    rgba: Quat = (0.8, 0.45, 0.2, 1.0)

    @classmethod
    def from_dict(cls, d: object, what: str = "scene object") -> SceneObject:
        """Parse ``{name, type: box|table, size, mass, friction, pose, fixed, rgba}``.

        ``pose`` is ``[x, y, z]``, ``[x, y, z, roll, pitch, yaw]`` or
        ``[x, y, z, qw, qx, qy, qz]``; ``rgba`` terms are in [0, 1]. ``what`` names the entry
        in messages until its name is known (e.g. ``scene[2]``).
        """
        m = mapping(d, what)
        if "name" not in m:
            raise CartesioError(f"{what} needs a 'name', got {quote(d)}")
        obj = f"scene object {quote(checked_name(m['name'], f'{what} name'))}"
        checked_keys(m, obj, OBJECT_KEYS)
        base = cls(name=m["name"])
        sx, sy, sz = numbers(m.get("size", base.size), f"{obj} size", (3,), 0.0, low_open=True)
        pos, quat = parse_pose(m.get("pose", [0.0, 0.0, 0.0]), f"{obj} pose")
        r, g, b, a = numbers(m.get("rgba", base.rgba), f"{obj} rgba", (4,), 0.0, 1.0)
        return cls(
            name=base.name,
            kind=choice(m.get("type", base.kind), f"{obj} type", OBJECT_TYPES),
            size=(sx, sy, sz),
            mass=positive(m.get("mass", base.mass), f"{obj} mass"),
            friction=number(m.get("friction", base.friction), f"{obj} friction", 0.0),
            pos=pos,
            quat=quat,
            fixed=boolean(m.get("fixed", base.fixed), f"{obj} fixed"),
            rgba=(r, g, b, a),
        )


def scene_objects_from_list(lst: Sequence[object] | None) -> list[SceneObject]:
    """Parse a ``scene:`` list (see :meth:`SceneObject.from_dict`); names must be unique."""
    if lst is None:
        return []
    entries = sequence(lst, "scene")
    objects = [SceneObject.from_dict(d, f"scene[{i}]") for i, d in enumerate(entries)]
    names = [o.name for o in objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise CartesioError(f"duplicate scene object names: {', '.join(duplicates)}")
    return objects
