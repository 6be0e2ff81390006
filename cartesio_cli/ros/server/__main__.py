"""``python -m cartesio_cli.ros.server STACK``: the ROS 2 API of a stack's controller.

By default the controller runs in a control process of its own (started here, ending with
this one); ``--attach NAME`` serves a control process that is already running (a bridge
restarted after a crash picks the loop up where it runs); ``--threaded`` runs the loop in a
thread of this process instead (the single-process server, for comparison). A program, not a
library: ``--threaded`` is where this command composes a session (the only part of the ROS 2
server that needs :mod:`cartesio_cli.session`). User errors print one line and exit with code 2.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import typer

from cartesio_cli.cli_options import (
    AttachOpt,
    BackendOpt,
    CoreNameOpt,
    DomainOpt,
    PlayTargetsOpt,
    RateOpt,
    RecordOpt,
    RtCpuOpt,
    RtPriorityOpt,
    StackDirOpt,
    SubnetOpt,
    duration_option,
    rate_option,
    robot_options,
    stack_folders,
    stack_path,
)
from cartesio_cli.entry import run_app
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.ros.server import CartesianServer, ServerConfig, serve, serve_control_process

OptionalStackArg = Annotated[
    Path | None,
    typer.Argument(
        help="Stack file, or a shipped stack's name (not with --attach).", parser=stack_path
    ),
]


def _print_ready(server: CartesianServer) -> None:
    tasks = list(server.bridge.latest.tasks)
    where = "thread" if server.owns_loop else f"control process {server.runner.name}"
    print(
        f"cartesio ROS 2 server ready: {len(tasks)} tasks ({', '.join(tasks)}), loop in "
        f"{where}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
        f"discovery {os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}",
        flush=True,
    )


@robot_options
def run_server(
    stack: OptionalStackArg = None,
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
    attach: AttachOpt = None,
    name: CoreNameOpt = None,
    threaded: Annotated[
        bool, typer.Option("--threaded", help="Run the loop in a thread of this process.")
    ] = False,
    record: RecordOpt = None,
    rt_cpu: RtCpuOpt = None,
    rt_priority: RtPriorityOpt = None,
) -> None:
    """Serve a stack's controller on ROS 2 (the server side of ``cartesio run --ros``)."""
    if (stack is None) == (attach is None):
        raise CartesioError("give a stack file, or --attach NAME of a running control process")
    config = ServerConfig(
        domain_id=domain_id,
        subnet=subnet,
        publish_rate=publish_rate,
        tf_rate=tf_rate,
        state_rate=state_rate,
        task_rate=state_rate,
        stack_dirs=stack_folders(stack_dir),
    )
    if threaded:
        assert stack is not None
        from cartesio_cli.session import Session

        session = Session.build(stack, robot, rate, backend)
        if not play_targets:
            session.loop.schedule = None  # a server is driven by its clients
        summary = serve(session, config, duration, _print_ready)
        print("timing: " + json.dumps(asdict(summary)), flush=True)
        return
    from cartesio_cli.realtime.launch import CoreOptions, CoreProcess

    core = None
    if stack is not None:
        options = CoreOptions(
            stack,
            name,
            rate,
            backend,
            robot=robot,
            play_targets=play_targets,
            record=record,
            rt_cpu=rt_cpu,
            rt_priority=rt_priority,
        )
        core = CoreProcess(options).start()
    try:
        name = core.name if core is not None else str(attach)
        summary = serve_control_process(name, config, duration, _print_ready)
    finally:
        if core is not None:
            core.stop()
    timing = core.timing if core is not None and core.timing else asdict(summary)
    print("timing: " + json.dumps(timing), flush=True)


def main() -> None:
    """``python -m cartesio_cli.ros.server``: user errors print one line, exit code 2."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(run_server)
    run_app(app, "python -m cartesio_cli.ros.server")


if __name__ == "__main__":
    main()
