"""``cartesio behave FILE``: run a behaviour file with live progress and a summary.

Registered on the main typer app by ``app.command()(behave)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from cartesio_cli.cli_options import (
    BehaviourBackendOpt,
    NoRecordOpt,
    OptionalRateOpt,
    RecordOpt,
    RtCpuOpt,
    RtPriorityOpt,
    VideoOpt,
    behaviour_path,
    exclusive,
)
from cartesio_cli.errors import CartesioError

if TYPE_CHECKING:
    from cartesio_cli.behave.runner import BehaviourResult, Listener, Transition

__all__ = ["behave"]

console = Console()


def behave(
    file: Annotated[
        Path,
        typer.Argument(
            help="Behaviour file, or a shipped behaviour's name (pick_box).",
            parser=behaviour_path,
        ),
    ],
    backend: BehaviourBackendOpt = "mujoco",
    connect: Annotated[
        bool,
        typer.Option("--connect", help="Drive a running `cartesio run --ros` server instead."),
    ] = False,
    video: VideoOpt = None,
    rate: OptionalRateOpt = None,
    record: RecordOpt = None,
    no_record: NoRecordOpt = False,
    realtime: Annotated[
        bool,
        typer.Option(
            "--realtime",
            help="Run the loop in a control process of its own at wall-clock rate (timing, as "
            "on a robot); the behaviour then commands it as a client, without ground-truth "
            "checks.",
        ),
    ] = False,
    rt_cpu: RtCpuOpt = None,
    rt_priority: RtPriorityOpt = None,
) -> None:
    """Run a behaviour (a state machine) against a backend, or a running server."""
    # Imported here: `cartesio --help` and `cartesio check` need none of the runtime.
    from cartesio_cli.behave.launch import behaviour_stack, open_realtime, open_session
    from cartesio_cli.behave.launch import connect as connect_robot
    from cartesio_cli.behave.progress import BehaviourProgress
    from cartesio_cli.behave.runner import load_behaviour, run_behaviour
    from cartesio_cli.stack.loader import load_problem

    exclusive(record=record, no_record=no_record)
    cls = load_behaviour(file)
    behaviour = cls()
    session: Any = None
    core: Any = None
    remote: Any = None
    listeners: list[Listener] = []
    if connect:
        if video is not None or record is not None or realtime:
            raise CartesioError(
                "--video, --record and --realtime need an in-process run (not --connect)"
            )
        no_record = True  # the server records its own run
        robot: Any = connect_robot(load_problem(behaviour_stack(cls, file)).scene)
        where = "the running server"
    else:
        if realtime and video is not None:
            raise CartesioError("--video renders offline runs only (drop --realtime)")
        where = f"the {backend} backend at {rate or cls.rate:g} Hz"
        if not no_record:
            from cartesio_cli.record.recorder import default_bag_path

            record = record or default_bag_path(file)
        if realtime:
            core, remote, robot = open_realtime(
                cls, file, backend, rate, record, rt_cpu, rt_priority
            )
            where += f", real time (control process {core.pid})"
            if record is not None:
                listeners.append(_remote_recorder(robot.client, cls.__name__))
        else:
            session, robot = open_session(cls, file, backend, rate, video)
            if record is not None:
                listeners.append(_recorder(session, record, cls.__name__))
    summary = (cls.__doc__ or "").strip().splitlines()
    console.print(f"[bold]{cls.__name__}[/] on {where}" + (f": {summary[0]}" if summary else ""))
    try:
        with BehaviourProgress(cls.__name__, lambda: robot.time, console) as progress:
            result = run_behaviour(
                behaviour, robot, [progress.on_transition, *listeners], on_state=progress.on_state
            )
    finally:
        if remote is not None:
            remote.close()
        if core is not None:
            core.stop()
        if session is not None:
            session.close()
        close = getattr(getattr(robot, "client", None), "close", None)
        if connect and close is not None:
            close()
    _summary(result, video, record)
    if core is not None:
        _timing(core, remote)
    if not result.success:
        raise typer.Exit(1)


def _timing(core: Any, remote: Any) -> None:
    """The control process's wall-clock timing (the CartesI/O paper's Fig. 2 numbers)."""
    t = core.timing
    if t:
        console.print(
            f"loop timing: {t['ticks']} ticks, period {t['period_mean'] * 1e3:.3f} ms (nominal "
            f"{remote.loop.dt * 1e3:.3f}), jitter RMS {t['jitter_rms'] * 1e3:.3f} ms (p99 "
            f"{t['jitter_p99'] * 1e3:.3f} ms); "
            f"{t['overruns']} ticks longer than the period "
            f"({100.0 * t['overruns'] / max(1, t['ticks']):.2f} %); compute p50 "
            f"{t['compute_p50'] * 1e3:.3f} ms, p99 {t['compute_p99'] * 1e3:.3f} ms; whole tick "
            f"(with a simulator's step) p50 {t.get('tick_p50', 0) * 1e3:.3f} ms, p99 "
            f"{t.get('tick_p99', 0) * 1e3:.3f} ms"
        )
    elif remote.error is not None:
        console.print(f"[bold red]the control loop stopped:[/] {remote.error}")


def _remote_recorder(client: Any, machine: str) -> Listener:
    """Every transition, to the control process's recording (a ``record_transition``)."""
    from cartesio_cli.runtime.commands import Command

    def on_transition(t: Transition) -> None:
        args = {"machine": machine, "source": t.source, "target": t.target, "event": t.event}
        client.call(Command("record_transition", None, args))

    return on_transition


def _recorder(session: Any, path: Path, machine: str) -> Listener:
    """Record the session to a bag; the returned listener records every transition."""
    from cartesio_cli.record.recorder import attach_recorder

    recorder = attach_recorder(session, path)

    def on_transition(t: Transition) -> None:
        recorder.record_transition(t.time, machine, t.source, t.target, t.event)

    return on_transition


def _summary(result: BehaviourResult, video: Path | None, record: Path | None) -> None:
    from cartesio_cli.behave.progress import result_table

    console.print(result_table(result))
    if result.metrics:
        table = Table(title="measured")
        table.add_column("what")
        table.add_column("value", justify="right")
        for key, value in result.metrics.items():
            table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
        console.print(table)
    speed = result.duration / result.wall if result.wall > 0 else 0.0
    console.print(
        f"{result.duration:.1f} s of control time in {result.wall:.1f} s wall ({speed:.1f}×)"
    )
    if result.traceback:
        console.print(result.traceback, style="dim", highlight=False)
    if result.success:
        console.print(f"[green]{result.name} succeeded[/] (final state '{result.final_state}')")
    else:
        console.print(f"[bold red]{result.name} failed:[/] {result.message}", highlight=False)
    if video is not None:
        console.print(f"video: {video}")
    if record is not None:
        console.print(f"recording: {record}")
