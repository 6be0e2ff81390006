"""``cartesio teleop``: jog a task from the keyboard (and a gamepad, when there is one)."""

from __future__ import annotations

from typing import Annotated

import typer

from cartesio_cli.cli_options import (
    BackendOpt,
    ConnectOpt,
    DomainOpt,
    LocalStackArg,
    PlayTargetsOpt,
    RateOpt,
    RobotOpt,
    SpeedOpt,
    name_text,
    number_in,
)
from cartesio_cli.entry import run_command
from cartesio_cli.repl.connection import ClientFactory, open_link
from cartesio_cli.teleop.app import run_keyboard

# Replaced in tests (or by another middleware) to build the --connect client.
CLIENT_FACTORY: ClientFactory | None = None


def teleop(
    stack: LocalStackArg = None,
    connect: ConnectOpt = False,
    task: Annotated[
        str | None,
        typer.Option(
            "--task", help="Task to jog first (default: the first one).", parser=name_text("task")
        ),
    ] = None,
    speed: SpeedOpt = 0.05,
    hold: Annotated[
        float,
        typer.Option(
            "--hold",
            parser=number_in(0, 10),
            help="Keep a key's motion going this long (s) to bridge the keyboard's repeat "
            "delay; 0 stops one velocity time-to-live after the last key event.",
        ),
    ] = 0.0,
    gamepad: Annotated[
        bool, typer.Option("--gamepad/--no-gamepad", help="Use a gamepad if one is found.")
    ] = True,
    domain_id: DomainOpt = None,
    rate: RateOpt = 1000.0,
    backend: BackendOpt = "kinematic",
    robot: RobotOpt = None,
    play_targets: PlayTargetsOpt = False,
) -> None:
    """Jog a task with the keyboard: w/s a/d r/f move, u/o i/k j/l rotate, +/- speed, q quits."""
    from cartesio_cli.session import RobotSource

    link = open_link(
        stack,
        connect,
        domain_id,
        RobotSource(robot_file=robot) if robot is not None else None,
        rate,
        backend,
        play_targets,
        CLIENT_FACTORY,
    )
    with link:
        run_keyboard(link.client("teleop"), task=task, speed=speed, hold=hold, gamepad=gamepad)


def main() -> None:
    """``python -m cartesio_cli.teleop``."""
    run_command(teleop)
