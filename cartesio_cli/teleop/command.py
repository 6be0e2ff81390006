"""``cartesio teleop``: jog a task from the keyboard (and a gamepad, when there is one)."""

from __future__ import annotations

from typing import Annotated

import typer

from cartesio_cli.cli_options import (
    SpeedOpt,
    name_text,
    number_in,
)
from cartesio_cli.client.connection import ClientFactory, LinkOptions, link_options
from cartesio_cli.entry import run_command
from cartesio_cli.teleop.app import run_keyboard

# Replaced in tests (or by another middleware) to build the --connect client.
CLIENT_FACTORY: ClientFactory | None = None


@link_options
def teleop(
    link: LinkOptions,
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
) -> None:
    """Jog a task with the keyboard: w/s a/d r/f move, u/o i/k j/l rotate, +/- speed, q quits."""
    with link.open(CLIENT_FACTORY) as opened:
        run_keyboard(opened.client("teleop"), task=task, speed=speed, hold=hold, gamepad=gamepad)


def main() -> None:
    """``python -m cartesio_cli.teleop``."""
    run_command(teleop)
