"""Single key presses from the terminal, without waiting for Enter (POSIX terminals)."""

from __future__ import annotations

import os
import select
import sys
from types import TracebackType
from typing import Any, TextIO

from cartesio_cli.errors import CartesioError

# Escape sequences of the keys teleoperation uses (xterm and VT100 flavours).
ESCAPES = {
    "\x1b[A": "UP",
    "\x1b[B": "DOWN",
    "\x1b[C": "RIGHT",
    "\x1b[D": "LEFT",
    "\x1bOA": "UP",
    "\x1bOB": "DOWN",
    "\x1bOC": "RIGHT",
    "\x1bOD": "LEFT",
    "\x1b[5~": "PGUP",
    "\x1b[6~": "PGDN",
}


def decode(data: str) -> list[str]:
    """Split terminal input into keys: characters, named escape sequences, ``ESC``."""
    keys: list[str] = []
    i = 0
    while i < len(data):
        if data[i] == "\x1b":
            for seq, name in ESCAPES.items():
                if data.startswith(seq, i):
                    keys.append(name)
                    i += len(seq)
                    break
            else:
                if data.startswith("\x1b[", i):  # an unknown sequence: skip it whole
                    j = i + 2
                    while j < len(data) and not data[j].isalpha() and data[j] != "~":
                        j += 1
                    i = j + 1
                else:
                    keys.append("ESC")
                    i += 1
            continue
        keys.append(data[i])
        i += 1
    return keys


class KeyReader:
    """Puts the terminal in cbreak mode (keys arrive at once, no echo) while in use."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stdin
        self._saved: Any = None

    def __enter__(self) -> KeyReader:
        import termios
        import tty

        if not self.stream.isatty():
            raise CartesioError("keyboard teleoperation needs a terminal (stdin is not a tty)")
        fd = self.stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        import termios

        if self._saved is not None:
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def read(self, timeout: float) -> list[str]:
        """The keys pressed within ``timeout`` seconds (empty if none)."""
        fd = self.stream.fileno()
        ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
        if not ready:
            return []
        data = os.read(fd, 256).decode("utf-8", errors="ignore")
        if data.endswith("\x1b") or data.endswith("\x1b["):  # the rest of a sequence follows
            more, _, _ = select.select([fd], [], [], 0.01)
            if more:
                data += os.read(fd, 64).decode("utf-8", errors="ignore")
        return decode(data)
