"""``python -m cartesio_cli.control_process STACK --name NAME``: the control loop, alone in its
process, served to clients over shared memory until SIGINT/SIGTERM (or ``--duration``).

It prints one JSON line when it serves (``{"ready": NAME, "pid": ..., "rt": [...]}``) and one
with its timing when it ends. User errors print one line and exit with code 2.
"""

from __future__ import annotations

import json
import os
import signal
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import typer

from cartesio_cli.cli_options import (
    BackendOpt,
    BagStorageOpt,
    CoreNameOpt,
    FeedbackOpt,
    PlayTargetsOpt,
    RateOpt,
    RecordOpt,
    RtCpuOpt,
    RtLockOpt,
    RtPriorityOpt,
    StackArg,
    duration_option,
    robot_options,
)
from cartesio_cli.control_process.core import ControlCore
from cartesio_cli.control_process.rt import RealtimeOptions, apply, die_with_parent
from cartesio_cli.entry import run_app
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.runtime.snapshot import task_frames as snapshot_frames
from cartesio_cli.session import Session


@robot_options
def run_core(
    stack: StackArg,
    name: CoreNameOpt = None,
    rate: RateOpt = 1000.0,
    duration: Annotated[
        float | None, duration_option("Stop after this many seconds (default: on SIGTERM).")
    ] = None,
    backend: BackendOpt = "kinematic",
    feedback: FeedbackOpt = False,
    play_targets: PlayTargetsOpt = False,
    record: RecordOpt = None,
    bag_storage: BagStorageOpt = "mcap",
    rt_cpu: RtCpuOpt = None,
    rt_priority: RtPriorityOpt = None,
    rt_lock_memory: RtLockOpt = False,
    task_frames: Annotated[
        bool,
        typer.Option("--task-frames", help="Publish the task links' world poses every tick."),
    ] = False,
    with_parent: Annotated[
        bool, typer.Option("--die-with-parent", help="End when the parent process ends.")
    ] = False,
    robot: RobotSource | None = None,
) -> None:
    """Run a stack's control loop in this process and serve it to client processes."""
    if with_parent:
        die_with_parent()
    session = Session.build(stack, robot, rate, backend, feedback)
    if not play_targets:
        session.loop.schedule = None  # driven by its clients
    frames = snapshot_frames(session.loop) if task_frames else ()
    core = ControlCore(session, name or f"cartesio-{os.getpid()}", frames=frames)
    if record is not None:
        from cartesio_cli.record.recorder import BagRecording

        session.attach(BagRecording(Path(record), runner=core, storage=bag_storage, nice=10))
    report = apply(RealtimeOptions(rt_cpu, rt_priority, rt_lock_memory))
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda _s, _f: core.stop())

    def ready() -> None:
        print(json.dumps({"ready": core.name, "pid": os.getpid(), "rt": report}), flush=True)

    try:
        core.run(duration, on_ready=ready)
    finally:
        session.close()
    print("timing: " + json.dumps(asdict(core.timing.summary())), flush=True)


def main() -> None:
    """``python -m cartesio_cli.control_process``: user errors print one line, exit code 2."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(run_core)
    run_app(app, "python -m cartesio_cli.control_process")


if __name__ == "__main__":
    main()
