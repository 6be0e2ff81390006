"""``python -m cartesio_cli.ros.server STACK``: build a session and serve it on ROS 2.

A program, not a library: it is where this command's session is composed (the only part of
the ROS 2 server that needs :mod:`cartesio_cli.session`), like the ``cartesio`` CLI's
``run --ros``. User errors print one line and exit with code 2.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Annotated

import typer

from cartesio_cli.cli_options import (
    BackendOpt,
    DomainOpt,
    PlayTargetsOpt,
    RateOpt,
    StackArg,
    StackDirOpt,
    SubnetOpt,
    duration_option,
    rate_option,
    robot_options,
    stack_folders,
)
from cartesio_cli.entry import run_app
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.ros.server import CartesianServer, ServerConfig, serve
from cartesio_cli.session import Session


def _print_ready(server: CartesianServer) -> None:
    import os

    tasks = list(server.bridge.latest.tasks)
    print(
        f"cartesio ROS 2 server ready: {len(tasks)} tasks ({', '.join(tasks)}), "
        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
        f"discovery {os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}",
        flush=True,
    )


@robot_options
def run_server(
    stack: StackArg,
    rate: RateOpt = 1000.0,
    duration: Annotated[
        float | None, duration_option("Stop after this many seconds (default: on SIGINT).")
    ] = None,
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    publish_rate: Annotated[
        float | None, rate_option("solution rate, Hz (default: every tick).")
    ] = None,
    tf_rate: Annotated[float, rate_option("/tf rate, Hz.")] = 100.0,
    state_rate: Annotated[float, rate_option("state and task topics rate, Hz.")] = 100.0,
    backend: BackendOpt = "kinematic",
    robot: RobotSource | None = None,
    play_targets: PlayTargetsOpt = False,
    stack_dir: StackDirOpt = None,
) -> None:
    """Serve a stack's controller on ROS 2 (the server side of ``cartesio run --ros``)."""
    session = Session.build(stack, robot, rate, backend)
    if not play_targets:
        session.loop.schedule = None  # a server is driven by its clients
    config = ServerConfig(
        domain_id=domain_id,
        subnet=subnet,
        publish_rate=publish_rate,
        tf_rate=tf_rate,
        state_rate=state_rate,
        task_rate=state_rate,
        stack_dirs=stack_folders(stack_dir),
    )
    summary = serve(session, config, duration, _print_ready)
    print("timing: " + json.dumps(asdict(summary)), flush=True)


def main() -> None:
    """``python -m cartesio_cli.ros.server``: user errors print one line, exit code 2."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(run_server)
    run_app(app, "python -m cartesio_cli.ros.server")


if __name__ == "__main__":
    main()
