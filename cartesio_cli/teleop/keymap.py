"""Which key does what in keyboard teleoperation (pure data, no terminal)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Linear speed steps (m/s); the angular speed is ANGULAR_RATIO times the linear one (rad/s).
SPEEDS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
ANGULAR_RATIO = 5.0

# key -> (twist axis 0..5 = vx vy vz wx wy wz, sign); axes are the task's base-link axes.
MOTION_KEYS: dict[str, tuple[int, float]] = {
    "w": (0, +1.0),
    "s": (0, -1.0),
    "a": (1, +1.0),
    "d": (1, -1.0),
    "r": (2, +1.0),
    "f": (2, -1.0),
    "UP": (0, +1.0),
    "DOWN": (0, -1.0),
    "LEFT": (1, +1.0),
    "RIGHT": (1, -1.0),
    "PGUP": (2, +1.0),
    "PGDN": (2, -1.0),
    "u": (3, +1.0),
    "o": (3, -1.0),
    "i": (4, +1.0),
    "k": (4, -1.0),
    "j": (5, +1.0),
    "l": (5, -1.0),
}
ACTION_KEYS: dict[str, str] = {
    "+": "faster",
    "=": "faster",
    "-": "slower",
    "_": "slower",
    "\t": "next",
    "n": "next",
    "p": "previous",
    " ": "stop",
    "q": "quit",
    "ESC": "quit",
    "\x04": "quit",
    "\x03": "quit",
    "h": "help",
    "?": "help",
}

HELP = (
    "w/s x  a/d y  r/f z (arrows, PgUp/PgDn too)   u/o roll  i/k pitch  j/l yaw   "
    "+/- speed   Tab/n p task   1-9 pick   space stop   q quit"
)


@dataclass(frozen=True)
class Action:
    """What a key asks for: ``move`` (with a unit ``direction``), ``select`` (``index``),
    ``faster``, ``slower``, ``next``, ``previous``, ``stop``, ``quit``, ``help`` or ``none``."""

    kind: str
    direction: np.ndarray | None = None
    index: int = -1


def action_for(key: str) -> Action:
    """The action bound to ``key`` (``none`` for an unbound key)."""
    if key in MOTION_KEYS:
        axis, sign = MOTION_KEYS[key]
        direction = np.zeros(6)
        direction[axis] = sign
        return Action("move", direction)
    if key in ACTION_KEYS:
        return Action(ACTION_KEYS[key])
    if len(key) == 1 and key in "123456789":
        return Action("select", index=int(key) - 1)
    return Action("none")


def speed_step(speed: float) -> int:
    """The index of the speed step closest to ``speed`` (m/s)."""
    return int(np.argmin([abs(s - speed) for s in SPEEDS]))


def twist(direction: np.ndarray, linear_speed: float) -> np.ndarray:
    """Scale a direction (unit or stick deflection per axis) to a twist ``[v, ω]``."""
    scale = np.r_[np.full(3, linear_speed), np.full(3, linear_speed * ANGULAR_RATIO)]
    return np.asarray(direction, dtype=float) * scale
