"""How every ``cartesio`` program ends: one line per error, never a traceback.

:func:`run_app` runs a typer app as a program. A :class:`CartesioError` (the user can fix it)
prints ``error: <message>`` and exits 2. Anything else is a bug: it prints one line naming the
command, the file it was given and what failed, and exits 3; ``--debug`` anywhere on the
command line (or ``CARTESIO_DEBUG=1``) shows the traceback instead.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cartesio_cli.errors import CartesioError

DEBUG_FLAG = "--debug"
DEBUG_ENV = "CARTESIO_DEBUG"
#: Longest piece of an exception's text quoted back (inputs can be megabytes long).
MAX_QUOTE = 200

EXIT_USER_ERROR = 2
EXIT_INTERNAL_ERROR = 3
EXIT_INTERRUPTED = 130


def debug_requested(argv: Sequence[str]) -> bool:
    """Whether ``--debug`` is on the command line or ``CARTESIO_DEBUG`` is set (not 0)."""
    return DEBUG_FLAG in argv or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def shorten(text: str, limit: int = MAX_QUOTE) -> str:
    """``text`` on one line, cut to ``limit`` characters (with the total length)."""
    flat = " ".join(text.split())
    if len(flat) <= limit:
        return flat
    return f"{flat[:limit]}... ({len(flat)} characters)"


def _command_words(argv: Sequence[str]) -> tuple[str, str | None]:
    """(the sub-command words, the first file-like argument) of a command line."""
    words: list[str] = []
    for arg in argv:
        if arg.startswith("-"):
            break
        words.append(arg)
    files = [a for a in argv if not a.startswith("-") and _looks_like_file(a)]
    command = " ".join(w for w in words if w not in files)
    return command, files[0] if files else None


def _looks_like_file(arg: str) -> bool:
    try:
        return Path(arg).suffix != "" or Path(arg).exists()
    except (OSError, ValueError):
        return False


def _where(exc: BaseException) -> str:
    """``module/file.py:line`` of the innermost frame inside this package."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename != __file__]
    ours = [f for f in frames if "cartesio_cli" in Path(f.filename).parts] or frames[-1:]
    if not ours:
        return "?"
    frame = ours[-1]
    path = Path(frame.filename)
    parts = path.parts
    name = "/".join(parts[parts.index("cartesio_cli") :]) if "cartesio_cli" in parts else path.name
    return f"{name}:{frame.lineno}"


def internal_error_line(prog: str, argv: Sequence[str], exc: BaseException) -> str:
    """The one line printed for an unexpected exception."""
    command, file = _command_words(argv)
    subject = " ".join(p for p in (prog, command) if p)
    if file is not None:
        subject += f" {shorten(file, 80)}"
    detail = shorten(f"{type(exc).__name__}: {exc}")
    return (
        f"{subject}: internal error: {detail} (at {_where(exc)}; "
        f"run with {DEBUG_FLAG} or {DEBUG_ENV}=1 for the traceback)"
    )


def run_app(app: Any, prog: str = "cartesio", argv: Sequence[str] | None = None) -> None:
    """Run a typer/click ``app`` as a program with cartesio's error handling (see module)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = debug_requested(args)
    args = [a for a in args if a != DEBUG_FLAG]
    if debug:
        os.environ[DEBUG_ENV] = "1"  # child processes (servers, writers) show theirs too
    try:
        app(args=args, prog_name=prog)
    except SystemExit:
        raise
    except CartesioError as exc:
        print(f"error: {exc.format()}", file=sys.stderr, flush=True)
        if debug:
            traceback.print_exc()
        sys.exit(EXIT_USER_ERROR)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        sys.exit(EXIT_INTERRUPTED)
    except Exception as exc:
        if debug:
            raise
        print(f"error: {internal_error_line(prog, args, exc)}", file=sys.stderr, flush=True)
        sys.exit(EXIT_INTERNAL_ERROR)


def run_command(command: Any) -> None:
    """Run one typer command function as a program (``python -m cartesio_cli.repl``)."""
    import typer

    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(command)
    run_app(app, f"python -m {command.__module__.rsplit('.', 1)[0]}")
