"""The interactive prompt: Python's ``code.InteractiveConsole`` with readline.

Why not ptpython/IPython: the stdlib console and GNU readline give history, tab completion
of the task variables and their helpers (``rlcompleter`` over :func:`dir`), and Ctrl-C
handling with no dependency, start instantly, and behave in any terminal, over ssh, in tmux
and under pexpect (no cursor-position queries or full-screen redraws). What the REPL adds
is in the namespace, not the line editor.

Every error prints as one line (``error: task 'LeftArm': ...``) and the session goes on;
``tb()`` shows the full traceback of the last one.
"""

from __future__ import annotations

import code
import contextlib
import os
import sys
import traceback
from pathlib import Path
from types import TracebackType
from typing import Any

from cartesio_cli.errors import CartesioError

PS1 = "cartesio> "
PS2 = "......... "
HISTORY_ENV = "CARTESIO_HISTORY"


def one_line(exc: BaseException) -> str:
    """An exception as the single line the REPL prints."""
    if isinstance(exc, CartesioError):
        return f"error: {exc.format()}"
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    if isinstance(exc, SyntaxError):
        where = f" (line {exc.lineno}, column {exc.offset})" if exc.lineno else ""
        return f"SyntaxError: {exc.msg}{where}"
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Console(code.InteractiveConsole):
    """An interactive console whose errors are one line and never end the session."""

    def __init__(self, namespace: dict[str, Any]) -> None:
        super().__init__(namespace, filename="<cartesio>")
        self.last_error: tuple[type[BaseException], BaseException, TracebackType | None] | None
        self.last_error = None
        namespace.setdefault("tb", self.print_last_traceback)

    def showtraceback(self) -> None:
        """Print the current exception as one line (the full one is kept for ``tb()``)."""
        kind, value, tb = sys.exc_info()
        if kind is None or value is None:
            return
        self.last_error = (kind, value, tb)
        sys.last_type, sys.last_value, sys.last_traceback = kind, value, tb
        self.write(one_line(value) + "\n")

    def showsyntaxerror(self, filename: str | None = None, **kwargs: Any) -> None:
        """Print a syntax error as one line."""
        kind, value, tb = sys.exc_info()
        if value is not None and kind is not None:
            self.last_error = (kind, value, tb)
            self.write(one_line(value) + "\n")

    def print_last_traceback(self) -> None:
        """The full traceback of the last error."""
        if self.last_error is None:
            print("no error so far")
            return
        traceback.print_exception(*self.last_error)


def setup_readline(namespace: dict[str, Any]) -> None:
    """Tab completion over ``namespace`` and a persistent history (when readline exists)."""
    try:
        import readline
        import rlcompleter
    except ImportError:  # pragma: no cover - Windows without pyreadline
        return
    completer = rlcompleter.Completer(namespace)
    readline.set_completer(completer.complete)
    readline.set_completer_delims(" \t\n`~!@#$%^&*()-=+[{]}\\|;:'\",<>/?")
    if "libedit" in (readline.__doc__ or ""):
        readline.parse_and_bind("bind ^I rl_complete")
    else:
        readline.parse_and_bind("tab: complete")
    history = _history_file()
    if history is None:
        return
    with contextlib.suppress(OSError):
        readline.read_history_file(history)
    readline.set_history_length(2000)
    import atexit

    def save() -> None:
        with contextlib.suppress(OSError):
            readline.write_history_file(history)

    atexit.register(save)


def _history_file() -> str | None:
    value = os.environ.get(HISTORY_ENV)
    if value is not None:
        return value or None
    return str(Path.home() / ".cartesio_history")


def interact(namespace: dict[str, Any], banner: str) -> None:
    """Run the prompt until Ctrl-D or ``exit()``."""
    setup_readline(namespace)
    sys.ps1, sys.ps2 = PS1, PS2
    Console(namespace).interact(banner=banner, exitmsg="")
