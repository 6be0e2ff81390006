"""Rules for input from outside: numbers, names, vectors, poses, sizes — one place for all.

Every boundary (command-line options, stack and robot files, runtime commands from the API,
ROS 2, the REPL and the web page) checks what it is given with these rules, so a value is
refused the same way wherever it comes from, and the message names the input and the rule:
``lambda must be a finite number in [0, 1], got 1e+300``. Inputs are quoted by
:func:`quote`, which shortens them (an input can be megabytes long) and escapes what a
terminal or a ROS string could not carry.

The limits below are physical or practical bounds, not type limits: a value outside them is
a mistake (a reference 10 km away, a limit of 1e-300), never a legitimate wish.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, close_matches

#: Longest quote of an input in a message (characters).
QUOTE_LENGTH = 60
#: Longest name of a task, link, joint, frame, module or controller.
MAX_NAME_LENGTH = 256
#: Largest coordinate accepted anywhere (m or rad): a robot does not work 1 km away.
MAX_COORDINATE = 1e3
#: Largest velocity command component (m/s, rad/s).
MAX_TWIST = 1e2
#: Largest force reference component (N, N·m): more than any robot this drives can push.
MAX_FORCE_REFERENCE = 1e4
#: Most waypoints in one command, entries of a posture or a weight list.
MAX_ITEMS = 1000
#: Longest waypoint time (s from now).
MAX_WAYPOINT_TIME = 3600.0
#: Largest JSON command (bytes) and its deepest nesting.
MAX_JSON_BYTES = 256_000
MAX_JSON_DEPTH = 16
#: A task's lambda is the fraction of its error corrected in one control period: above 1 the
#: velocity-level IK overshoots.
LAMBDA_MAX = 1.0
#: Largest soft-priority weight.
MAX_WEIGHT = 1e6
#: Tolerance on a quaternion's norm.
UNIT_TOLERANCE = 1e-3

_ROS_TOKEN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def quote(value: Any, limit: int = QUOTE_LENGTH) -> str:
    """A short, printable, ASCII-safe rendering of an input (for messages)."""
    if isinstance(value, float | int) and not isinstance(value, bool):
        text = f"{value:.6g}" if isinstance(value, float) else _int_text(value)
        return text
    text = ascii(value) if isinstance(value, str) else _short_repr(value, limit)
    if len(text) > limit:
        return f"{text[:limit]}... ({len(text)} characters)"
    return text


def _int_text(value: int) -> str:
    digits = len(str(abs(value))) if abs(value) < 10**4300 else 4300
    return str(value) if digits <= 20 else f"an integer of {digits} digits"


def _short_repr(value: Any, limit: int) -> str:
    if isinstance(value, list | tuple | dict) and len(value) > 8:
        return f"a {type(value).__name__} of {len(value)} items"
    try:
        text = ascii(value)
    except (RecursionError, ValueError):
        return f"a {type(value).__name__} nested too deeply"
    return text if len(text) <= 4 * limit else text[: 4 * limit]


def safe_text(text: str) -> str:
    """``text`` with anything UTF-8 cannot encode (lone surrogates) replaced: always sendable."""
    return text.encode("utf-8", "replace").decode("utf-8")


def _fail(what: str, rule: str, value: Any, **where: Any) -> CartesioError:
    return CartesioError(f"{what} must be {rule}, got {quote(value)}", **where)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (int, float or a NumPy scalar of them; not a bool)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def number(
    value: Any,
    what: str,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    **where: Any,
) -> float:
    """A finite real number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    x = math.nan
    if is_real(value):
        with contextlib.suppress(OverflowError):
            x = float(value)
    below = x <= low if low_open else x < low
    if not math.isfinite(x) or below or x > high:
        bracket = "(" if low_open else "["
        finite = math.isfinite(low) or math.isfinite(high)
        span = f" in {bracket}{low:g}, {high:g}]" if finite else ""
        raise _fail(what, f"a finite number{span}", value, **where)
    return x


def positive(value: Any, what: str, high: float = math.inf, **where: Any) -> float:
    """A finite number in ``(0, high]``."""
    return number(value, what, 0.0, high, low_open=True, **where)


def boolean(value: Any, what: str, **where: Any) -> bool:
    """``True`` or ``False`` (not 0, 1 or a string)."""
    if not isinstance(value, bool | np.bool_):
        raise _fail(what, "true or false", value, **where)
    return bool(value)


def integer(value: Any, what: str, low: int, high: int, **where: Any) -> int:
    """An integer in ``[low, high]`` (not a bool)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or not low <= value <= high
    ):
        raise _fail(what, f"an integer in [{low}, {high}]", value, **where)
    return int(value)


def name(value: Any, what: str, max_length: int = MAX_NAME_LENGTH, **where: Any) -> str:
    """A non-empty printable string (a task, link, joint, frame or controller name)."""
    if (
        not isinstance(value, str)
        or not value
        or len(value) > max_length
        or not value.isprintable()
        or value != value.strip()
    ):
        rule = f"a name of 1 to {max_length} printable characters"
        raise _fail(what, rule, value, **where)
    return value


def ros_token(value: Any, what: str, **where: Any) -> str:
    """A name usable as one token of a ROS 2 name: a letter, then letters, digits or ``_``."""
    text = name(value, what, **where)
    if not _ROS_TOKEN.match(text):
        raise _fail(what, "a letter then letters, digits or '_' (a ROS 2 name)", value, **where)
    return text


def choice(value: Any, what: str, options: Sequence[str], **where: Any) -> str:
    """One of ``options`` (exactly)."""
    if not isinstance(value, str) or value not in options:
        from cartesio_cli.errors import close_matches

        suggestions = close_matches(value, options) if isinstance(value, str) else []
        raise CartesioError(
            f"{what} must be one of {', '.join(options)}, got {quote(value)}",
            suggestions=suggestions,
            **where,
        )
    return value


def sequence(
    value: Any, what: str, min_items: int = 0, max_items: int = MAX_ITEMS, **where: Any
) -> list[Any]:
    """A list (or tuple) of ``min_items`` to ``max_items`` items."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple):
        raise _fail(what, f"a list of {min_items} to {max_items} items", value, **where)
    if not min_items <= len(value) <= max_items:
        raise CartesioError(
            f"{what} must have {min_items} to {max_items} items, got {len(value)}", **where
        )
    return list(value)


def vector(
    value: Any, what: str, size: int, bound: float = MAX_COORDINATE, **where: Any
) -> np.ndarray:
    """``size`` finite numbers, each within ``±bound``."""
    items = sequence(value, what, size, size, **where)
    if all(type(x) is float and math.isfinite(x) and -bound <= x <= bound for x in items):
        return np.asarray(items, dtype=float)  # the common case; else the culprit is named:
    for i, item in enumerate(items):
        number(item, f"{what}[{i}]", -bound, bound, **where)
    return np.asarray(items, dtype=float)


def array(
    value: Any, what: str, shape: tuple[int, ...], bound: float = MAX_COORDINATE, **where: Any
) -> np.ndarray:
    """``value`` as a float array of ``shape``, finite and within ``±bound``."""
    try:
        result = np.asarray(value, dtype=float).reshape(shape)
    except (TypeError, ValueError, OverflowError):
        raise CartesioError(
            f"{what} must have shape {shape}, got {quote(value)}", **where
        ) from None
    if not np.all(np.isfinite(result)):
        raise CartesioError(f"{what} is not finite: {quote(result.tolist())}", **where)
    if result.size and float(np.abs(result).max()) > bound:
        raise CartesioError(
            f"{what} is out of range (|x| <= {bound:g}): {quote(result.tolist())}", **where
        )
    return result


_IDENTITY3 = np.eye(3)


def se3(value: Any, what: str = "pose", **where: Any) -> pin.SE3:
    """A finite ``pinocchio.SE3`` with a proper rotation (orthonormal, det +1)."""
    if not isinstance(value, pin.SE3):
        raise CartesioError(f"{what} must be a pinocchio.SE3, got {type(value).__name__}", **where)
    translation, rotation = value.translation, value.rotation
    if not float(np.abs(translation).max()) <= MAX_COORDINATE:  # NaN too: then named
        array(translation, f"{what} translation", (3,), **where)
    if not float(np.abs(rotation).max()) <= 2.0:
        array(rotation, f"{what} rotation", (3, 3), 2.0, **where)
    orthonormal = float(np.abs(rotation.T @ rotation - _IDENTITY3).max()) <= 1e-6
    (a, b, c), (d, e, f), (g, h, i) = rotation.tolist()
    if not orthonormal or a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0:
        raise CartesioError(f"{what} rotation is not a rotation matrix", **where)
    return pin.SE3(rotation, translation)


def se3_from_quaternion(
    position: Any, quaternion_xyzw: Any, what: str = "pose", **where: Any
) -> pin.SE3:
    """A pose from a position and an ``[x, y, z, w]`` unit quaternion (norm 1 ± 1e-3)."""
    p = array(position, "position" if what == "pose" else f"{what} position", (3,), **where)
    q = array(
        quaternion_xyzw,
        "quaternion" if what == "pose" else f"{what} quaternion",
        (4,),
        2.0,
        **where,
    )
    return pin.SE3(rotation_of(quaternion(q, "quaternion", **where)), p)


def se3_from_dict(value: Any, what: str = "pose", **where: Any) -> pin.SE3:
    """A pose from ``{"position": [x, y, z], "quaternion": [x, y, z, w]}``."""
    if not isinstance(value, Mapping) or set(value) != {"position", "quaternion"}:
        raise _fail(what, "{position: [x, y, z], quaternion: [x, y, z, w]}", value, **where)
    return se3_from_quaternion(value["position"], value["quaternion"], what, **where)


def quaternion(value: Any, what: str, **where: Any) -> np.ndarray:
    """An ``[x, y, z, w]`` unit quaternion (norm within :data:`UNIT_TOLERANCE` of 1)."""
    q = vector(value, what, 4, 2.0, **where)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise CartesioError(f"{what} {q.tolist()} is not unit (norm {norm:.4g})", **where)
    return q


def rotation_of(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix of a (checked) ``[x, y, z, w]`` quaternion, normalised exactly."""
    x, y, z, w = (float(c) for c in quaternion_xyzw)
    return np.asarray(pin.Quaternion(w, x, y, z).normalized().matrix())


def pose(value: Any, what: str = "pose", **where: Any) -> tuple[np.ndarray, np.ndarray]:
    """A ``{"position": [x, y, z], "quaternion": [x, y, z, w]}`` mapping, checked."""
    if not isinstance(value, Mapping) or set(value) != {"position", "quaternion"}:
        raise _fail(what, "{position: [x, y, z], quaternion: [x, y, z, w]}", value, **where)
    return (
        vector(value["position"], f"{what} position", 3, **where),
        quaternion(value["quaternion"], f"{what} quaternion", **where),
    )


def mapping(value: Any, what: str, max_items: int = MAX_ITEMS, **where: Any) -> dict[Any, Any]:
    """A mapping of at most ``max_items`` entries."""
    if not isinstance(value, Mapping):
        raise _fail(what, "a mapping", value, **where)
    if len(value) > max_items:
        raise CartesioError(f"{what} must have at most {max_items} entries, got {len(value)}")
    return dict(value)


def json_depth(value: Any, limit: int = MAX_JSON_DEPTH) -> int:
    """Nesting depth of JSON-like data (stops counting past ``limit``)."""
    depth, level = 0, [(value, 1)]
    while level:
        item, d = level.pop()
        if d > limit:
            return d
        depth = max(depth, d)
        if isinstance(item, dict):
            level.extend((v, d + 1) for v in item.values())
        elif isinstance(item, list):
            level.extend((v, d + 1) for v in item)
    return depth


def checked_keys(value: object, what: str, allowed: Sequence[str]) -> dict[str, Any]:
    """``value`` as a mapping whose keys are all in ``allowed`` (close matches suggested)."""
    m = mapping(value, what)
    for key in m:
        if key not in allowed:
            raise CartesioError(
                f"{what}: unknown key {quote(key)} (allowed: {', '.join(sorted(allowed))})",
                suggestions=close_matches(key, allowed) if isinstance(key, str) else [],
            )
    return m


def numbers(
    value: object,
    what: str,
    sizes: Sequence[int],
    low: float = -MAX_COORDINATE,
    high: float = MAX_COORDINATE,
    *,
    low_open: bool = False,
) -> tuple[float, ...]:
    """A list of finite numbers in ``[low, high]`` whose length is one of ``sizes``."""
    items = sequence(value, what)
    if len(items) not in sizes:
        counts = " or ".join(", ".join(str(n) for n in sizes).rsplit(", ", 1))
        raise CartesioError(f"{what} must have {counts} numbers, got {quote(value)}")
    return tuple(
        number(v, f"{what}[{i}]", low, high, low_open=low_open) for i, v in enumerate(items)
    )


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF convention (R = Rz(yaw) Ry(pitch) Rx(roll)) -> w-first quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
