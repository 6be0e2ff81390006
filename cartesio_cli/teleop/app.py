"""The teleoperation loop: keys (and a gamepad) in, twists out, one status line on screen."""

from __future__ import annotations

import contextlib
import sys
import time
from typing import Any, TextIO

import numpy as np

from cartesio_cli.teleop.gamepad import Gamepad, PadState, open_gamepad, pad_direction, pressed
from cartesio_cli.teleop.jogger import Jogger
from cartesio_cli.teleop.keyboard import KeyReader
from cartesio_cli.teleop.keymap import HELP, action_for

LOOP_PERIOD = 0.02  # s: key polling, gamepad sampling and twist resend period
STATUS_PERIOD = 0.1  # s: status line refresh


def status_line(jogger: Jogger) -> str:
    """One line: task, speed, control time, position, reference speed, last command, state."""
    snapshot = jogger.client.get_state()
    task = snapshot.tasks[jogger.task]
    xyz = task.pose.translation if task.pose is not None else np.zeros(3)
    twist = task.velocity_reference if task.velocity_reference is not None else np.zeros(6)
    last = jogger.last_command_time
    moving = "moving" if task.state == "reaching" else "holding"
    return (
        f"[{jogger.task} in {task.base_link}, {task.control_mode}] "
        f"speed {jogger.linear_speed:.2f} m/s {jogger.angular_speed:.2f} rad/s | "
        f"t {snapshot.time:.3f} | x {xyz[0]:+.4f} y {xyz[1]:+.4f} z {xyz[2]:+.4f} | "
        f"v {np.linalg.norm(twist[:3]):.3f} w {np.linalg.norm(twist[3:]):.3f} | "
        f"cmd {'-' if last is None else f'{last:.3f}'} | {moving}"
    )


class Teleop:
    """Runs :class:`Jogger` from key presses and gamepad samples until quit."""

    def __init__(
        self,
        jogger: Jogger,
        out: TextIO,
        hold: float = 0.0,
        pad: Gamepad | None = None,
    ) -> None:
        self.jogger = jogger
        self.out = out
        self.hold = hold
        self.pad = pad
        self._held: np.ndarray | None = None
        self._held_until = 0.0
        self._pad_state: PadState | None = None
        self._message_shown = ""

    def handle_key(self, key: str) -> bool:
        """Apply one key; False when it asks to quit."""
        action = action_for(key)
        jogger = self.jogger
        if action.kind == "move" and action.direction is not None:
            jogger.command(action.direction)
            self._held, self._held_until = action.direction, time.monotonic() + self.hold
        elif action.kind == "quit":
            return False
        elif action.kind in ("faster", "slower", "stop"):
            getattr(jogger, action.kind)()
            self._held = None
        elif action.kind == "next":
            jogger.select(jogger.index + 1)
        elif action.kind == "previous":
            jogger.select(jogger.index - 1)
        elif action.kind == "select" and action.index < len(jogger.tasks):
            jogger.select(action.index)
        elif action.kind == "help":
            self.say(HELP)
        return True

    def handle_pad(self) -> None:
        """Sample the gamepad: buttons act on press, a deflected stick sends a twist."""
        if self.pad is None:
            return
        state = self.pad.poll()
        for action in pressed(self._pad_state, state):
            if action == "next":
                self.jogger.select(self.jogger.index + 1)
            else:
                getattr(self.jogger, action)()
        self._pad_state = state
        direction = pad_direction(state)
        if np.any(direction):
            self.jogger.command(direction)

    def repeat_held(self) -> None:
        """With ``hold`` > 0: keep a key's motion going across the keyboard's repeat delay."""
        if self._held is not None and time.monotonic() < self._held_until:
            self.jogger.command(self._held)
        else:
            self._held = None

    def say(self, text: str) -> None:
        """Print a message above the status line."""
        self.out.write("\r\x1b[K" + text + "\n")
        self.out.flush()

    def draw(self) -> None:
        """Redraw the status line (and any new message)."""
        message = self.jogger.message
        if message and message != self._message_shown:
            self._message_shown = message
            self.say(message)
        self.out.write("\r\x1b[K" + status_line(self.jogger))
        self.out.flush()

    def run(self, reader: KeyReader) -> None:
        """Poll keys and the pad every :data:`LOOP_PERIOD` until a quit key."""
        next_draw = 0.0
        while True:
            keys = reader.read(LOOP_PERIOD)
            if not all(self.handle_key(key) for key in keys):
                return
            if not any(action_for(k).kind == "move" for k in keys) and self.hold > 0:
                self.repeat_held()
            self.handle_pad()
            if time.monotonic() >= next_draw:
                self.draw()
                next_draw = time.monotonic() + STATUS_PERIOD


def run_keyboard(
    client: Any,
    task: str | None = None,
    speed: float = 0.05,
    hold: float = 0.0,
    gamepad: bool = True,
    out: TextIO | None = None,
) -> None:
    """Keyboard (and gamepad) teleoperation of ``client``'s tasks until 'q'."""
    stream = out or sys.stdout
    jogger = Jogger(client, speed=speed)
    pad, note = open_gamepad() if gamepad else (None, "gamepad off")
    teleop = Teleop(jogger, stream, hold, pad)
    try:
        with KeyReader() as reader:
            if task is not None:
                jogger.select_name(task)
            else:
                jogger.select(0)
            teleop.say(f"teleop: {', '.join(jogger.tasks)}; {note}")
            teleop.say(HELP)
            with contextlib.suppress(KeyboardInterrupt):
                teleop.run(reader)
    finally:
        jogger.close()
        if pad is not None:
            pad.close()
        stream.write("\n")
        stream.flush()
