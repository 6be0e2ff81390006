"""Command-line options shared by the interactive tools (``repl``, ``teleop``)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from cartesio_cli.errors import CartesioError

StackArg = Annotated[
    Path | None, typer.Argument(help="Stack file: run its controller here, in the background.")
]
ConnectOpt = Annotated[
    bool,
    typer.Option("--connect", help="Talk to a running controller server (ROS 2) instead."),
]
DomainOpt = Annotated[
    int | None,
    typer.Option("--domain-id", help="With --connect: the server's ROS_DOMAIN_ID (default: env)."),
]
RateOpt = Annotated[float, typer.Option("--rate", help="Control rate of a local controller, Hz.")]
BackendOpt = Annotated[str, typer.Option("--backend", help="kinematic or mujoco (local).")]
RobotOpt = Annotated[
    Path | None, typer.Option("--robot", help="Robot file, if the stack has no 'robot:' key.")
]
TargetsOpt = Annotated[
    bool,
    typer.Option("--play-targets", help="Play the stack's 'targets:' (skipped by default)."),
]

DEFAULTS: dict[str, Any] = {
    "rate": 1000.0,
    "backend": "kinematic",
}


def standalone(command: Callable[..., Any]) -> None:
    """Run one typer command as a program (``python -m ...``); user errors print one line."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(command)
    try:
        app()
    except CartesioError as exc:
        Console(stderr=True).print(f"[bold red]error:[/] {exc.format()}", highlight=False)
        sys.exit(2)
