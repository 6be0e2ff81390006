"""Gamepad teleoperation through pygame (SDL), used when pygame and a pad are present.

Sticks give a continuous direction (left stick: x/y, triggers: z, right stick: yaw and
pitch); buttons: A stop, B next task, LB slower, RB faster. Centred sticks send nothing,
so the controller's velocity time-to-live stops the task.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DEADZONE = 0.15

# SDL's standard layout (Xbox-style pads): axis and button indices.
AXIS_LEFT_X, AXIS_LEFT_Y, AXIS_LT, AXIS_RIGHT_X, AXIS_RIGHT_Y, AXIS_RT = range(6)
BUTTONS = {0: "stop", 1: "next", 4: "slower", 5: "faster"}


@dataclass
class PadState:
    """Axes in [-1, 1] and pressed buttons, as read from a pad."""

    axes: list[float]
    buttons: list[bool] = field(default_factory=list)


def _axis(axes: list[float], index: int) -> float:
    value = axes[index] if index < len(axes) else 0.0
    return 0.0 if abs(value) < DEADZONE else float(value)


def _trigger(axes: list[float], index: int) -> float:
    # Triggers rest at -1 and read +1 fully pressed.
    value = (axes[index] + 1.0) / 2.0 if index < len(axes) else 0.0
    return 0.0 if value < DEADZONE else float(value)


def pad_direction(state: PadState) -> np.ndarray:
    """The 6-D direction (each component in [-1, 1]) the sticks ask for."""
    axes = state.axes
    return np.array(
        [
            -_axis(axes, AXIS_LEFT_Y),
            -_axis(axes, AXIS_LEFT_X),
            _trigger(axes, AXIS_RT) - _trigger(axes, AXIS_LT),
            0.0,
            -_axis(axes, AXIS_RIGHT_Y),
            -_axis(axes, AXIS_RIGHT_X),
        ]
    )


def pressed(previous: PadState | None, state: PadState) -> list[str]:
    """Actions of the buttons that went down since ``previous``."""
    before = previous.buttons if previous is not None else []
    actions = []
    for index, action in BUTTONS.items():
        now = index < len(state.buttons) and state.buttons[index]
        was = index < len(before) and before[index]
        if now and not was:
            actions.append(action)
    return actions


class Gamepad:
    """The first joystick SDL sees."""

    def __init__(self, pygame: Any, joystick: Any) -> None:
        self._pygame = pygame
        self._joystick = joystick
        self.name = str(joystick.get_name())
        self.previous: PadState | None = None

    def poll(self) -> PadState:
        """Read the axes and buttons now."""
        self._pygame.event.pump()
        js = self._joystick
        return PadState(
            [float(js.get_axis(i)) for i in range(js.get_numaxes())],
            [bool(js.get_button(i)) for i in range(js.get_numbuttons())],
        )

    def close(self) -> None:
        """Let go of SDL."""
        self._pygame.quit()


def open_gamepad() -> tuple[Gamepad | None, str]:
    """The first gamepad, or None with the reason (pygame missing, no pad plugged in)."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    try:
        import pygame
    except ImportError:
        return None, "no gamepad support (pip install pygame)"
    pygame.display.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        pygame.quit()
        return None, "no gamepad found"
    joystick = pygame.joystick.Joystick(0)
    joystick.init()
    return Gamepad(pygame, joystick), f"gamepad: {joystick.get_name()}"
