"""The ``cartesio`` command line (typer + rich)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table
from rich.tree import Tree

from cartesio_cli.behave.cli import behave
from cartesio_cli.cli_options import (
    DEFAULT_WEB_HOST,
    DEFAULT_WEB_PORT,
    BackendOpt,
    BagStorageOpt,
    DomainOpt,
    DurationOpt,
    FeedbackOpt,
    NoRecordOpt,
    PacedOpt,
    RateOpt,
    RecordOpt,
    RosOpt,
    RtCpuOpt,
    RtPriorityOpt,
    SnapshotOpt,
    StackArg,
    StackDirOpt,
    SubnetOpt,
    VideoOpt,
    ViewerOpt,
    WebHostOpt,
    WebOpt,
    WebPortOpt,
    exclusive,
    output_path,
    robot_options,
    stack_folders,
)
from cartesio_cli.entry import run_app
from cartesio_cli.errors import CartesioError
from cartesio_cli.record_commands import register as register_record_commands
from cartesio_cli.repl.command import repl
from cartesio_cli.ros.cli import ros_app
from cartesio_cli.stack.loader import load_problem
from cartesio_cli.teleop.command import teleop

if TYPE_CHECKING:
    from cartesio_cli.interface.base import CartesianInterface
    from cartesio_cli.robot.model import RobotModel
    from cartesio_cli.robot.source import RobotSource
    from cartesio_cli.runtime.loop import RunStats
    from cartesio_cli.session import Session
    from cartesio_cli.stack.problem import Problem
    from cartesio_cli.tasks.base import Task

app = typer.Typer(
    help="Cartesian control of redundant, floating-base robots from a YAML stack.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)


def _print_warnings(problem: Problem) -> None:
    for warning in problem.warnings:
        err_console.print(f"[yellow]warning:[/] {warning}", highlight=False)


def _describe(task: Task) -> str:
    spec = task.spec
    parts = [f"[bold]{task.label}[/]", f"[cyan]{spec.type}[/]"]
    if spec.distal_link is not None:
        parts.append(f"{spec.distal_link} in {getattr(task, 'base_link', spec.base_link)}")
    if spec.parent is not None:
        parts.append(f"of {spec.parent}")
    parts.append(f"rows {len(task.rows)}/{task.full_size}")
    parts.append(f"λ {task.lambda_:g}")
    w = np.unique(task.weights)
    parts.append(f"w {w[0]:g}" if w.size == 1 else f"w {w.min():g}..{w.max():g}")
    if not task.active:
        parts.append("[dim](inactive)[/]")
    return "  ".join(parts)


def _hierarchy(problem: Problem, robot: RobotModel, controller: CartesianInterface) -> Tree:
    base = "floating base" if robot.floating_base else "fixed base"
    tree = Tree(
        f"[bold]{problem.source or 'stack'}[/] — robot [bold]{robot.config.name}[/] "
        f"({base}, {len(robot.joint_names)} joints, nv {robot.nv})"
    )
    hierarchy = controller.hierarchy()
    for i, level in enumerate(hierarchy.levels):
        branch = tree.add(f"[magenta]level {i}[/] (priority {'highest' if i == 0 else i})")
        for task in level:
            branch.add(_describe(task))
    if hierarchy.equalities or hierarchy.bounds or hierarchy.inequalities:
        branch = tree.add("[magenta]constraints[/]")
        for task in hierarchy.equalities:
            branch.add(_describe(task) + "  [dim](equality)[/]")
        for label, kind in hierarchy.bounds:
            branch.add(f"[bold]{label}[/]  [cyan]{kind}[/]  [dim](bounds)[/]")
        for label, kind in hierarchy.inequalities:
            branch.add(f"[bold]{label}[/]  [cyan]{kind}[/]  [dim](inequality rows)[/]")
    options = problem.solver_options
    tree.add(
        f"[magenta]solver[/] ihqp on {options.back_end}, regularization "
        f"{options.regularization:g}, damping {options.damping:g}"
    )
    return tree


@app.command()
@robot_options
def check(stack: StackArg, robot: RobotSource | None = None) -> None:
    """Validate a stack against its robot and print its hierarchy.

    The same validation as ``run`` (it builds the same session, on the kinematic backend),
    plus the stack's MuJoCo scene objects when MuJoCo is installed.
    """
    problem = load_problem(stack)  # a malformed file is refused before the runtime loads
    from cartesio_cli.session import Session

    session = Session.build(problem, robot)
    _print_warnings(session.problem)
    try:
        from cartesio_cli.backends.mujoco_scene import scene_objects_from_list
    except ImportError:
        err_console.print("note: MuJoCo is not installed: the scene objects were not checked")
    else:
        objects = list(session.robot.config.scene) + list(session.problem.scene)
        try:
            scene_objects_from_list(objects)
        except ValueError as exc:
            raise CartesioError(f"scene: {exc}", file=session.problem.source, key="scene") from None
    console.print(_hierarchy(session.problem, session.robot, session.controller))
    console.print("[green]stack is valid[/]")


def _error_columns(task: Task) -> tuple[str, str]:
    from cartesio_cli.stack.registry import Reference

    e = task.e[task.rows]
    reference = task.spec.task_type.reference
    if reference is Reference.POSE:
        lin = [r for r in task.rows if r < 3]
        ang = [r for r in task.rows if r >= 3]
        pos = f"{np.linalg.norm(task.e[lin]) * 1e3:.3f} mm" if lin else "-"
        rot = f"{np.linalg.norm(task.e[ang]) * 1e3:.3f} mrad" if ang else "-"
        return pos, rot
    if reference is Reference.POINT:
        return f"{np.linalg.norm(e) * 1e3:.3f} mm", "-"
    unit = "rad" if reference in (Reference.POSTURE, Reference.GAZE) else ""
    return f"{np.linalg.norm(e):.4f} {unit}".strip(), "-"


def _summary(session: Session, stats: RunStats, duration: float, rate: float) -> None:
    table = Table(title=f"{session.robot.config.name}: {duration:g} s at {rate:g} Hz")
    table.add_column("level")
    table.add_column("task")
    table.add_column("type")
    table.add_column("position / error", justify="right")
    table.add_column("orientation", justify="right")
    for i, level in enumerate(session.controller.hierarchy().levels):
        for task in level:
            table.add_row(str(i), task.label, task.spec.type, *_error_columns(task))
    console.print(table)
    median, p99, worst = stats.percentiles_us()
    timing = Table(title="per tick (kinematics + build + solve + integrate)")
    for col in ("ticks", "median", "p99", "max", "QP levels", "position limit", "velocity limit"):
        timing.add_column(col, justify="right")
    timing.add_row(
        str(len(stats.tick_times)),
        f"{median:.0f} µs",
        f"{p99:.0f} µs",
        f"{worst:.0f} µs",
        f"{stats.qp_levels}",
        _violations(stats.position_violations),
        _violations(stats.velocity_violations),
    )
    console.print(timing)
    bad = {k: v for k, v in stats.statuses.items() if k != "ok"}
    if bad:
        console.print(f"[yellow]solver:[/] {bad} ticks; first: {'; '.join(stats.messages)}")
    else:
        console.print("[green]solver: every tick solved[/]")


def _simulation_summary(session: Session) -> None:
    """How closely the simulated robot follows the IK (Cartesian tasks on world frames)."""
    from cartesio_cli.tasks.cartesian import CartesianTask

    sim: Any = session.backend
    table = Table(title="simulation: measured link vs IK reference")
    table.add_column("task")
    table.add_column("position error", justify="right")
    for task in session.controller.hierarchy().tasks():
        if isinstance(task, CartesianTask) and task.base_link == "world" and min(task.rows) < 3:
            try:
                measured = sim.body_pose(task.distal_link)
            except KeyError:
                continue
            error = np.linalg.norm(measured.translation - task.reference.translation)
            table.add_row(task.label, f"{error * 1e3:.1f} mm")
    base = sim.base_pose().translation if session.robot.floating_base else None
    console.print(table)
    if base is not None:
        console.print(f"base at x {base[0]:+.3f} y {base[1]:+.3f} z {base[2]:.3f} m")


def _violations(count: int) -> str:
    return "[green]0 violations[/]" if count == 0 else f"[red]{count} violations[/]"


@app.command()
@robot_options
def run(
    stack: StackArg,
    duration: DurationOpt = None,
    rate: RateOpt = 1000.0,
    backend: BackendOpt = "kinematic",
    feedback: FeedbackOpt = False,
    realtime: PacedOpt = False,
    viewer: ViewerOpt = False,
    video: VideoOpt = None,
    snapshot: SnapshotOpt = None,
    web: WebOpt = False,
    web_port: WebPortOpt = DEFAULT_WEB_PORT,
    web_host: WebHostOpt = DEFAULT_WEB_HOST,
    ros: RosOpt = False,
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    stack_dir: StackDirOpt = None,
    record: RecordOpt = None,
    no_record: NoRecordOpt = False,
    bag_storage: BagStorageOpt = "mcap",
    rt_cpu: RtCpuOpt = None,
    rt_priority: RtPriorityOpt = None,
    robot: RobotSource | None = None,
) -> None:
    """Run the stack's controller on a backend, record it, and print a summary.

    With --ros or --web the loop runs in a control process of its own (docs/runtime.md);
    --rt-cpu and --rt-priority are its real-time settings.
    """
    exclusive(record=record, no_record=no_record)
    exclusive(ros=ros, web=web)
    stack_dirs = stack_folders(stack_dir)
    from cartesio_cli.session import Session

    session = Session.build(stack, robot, rate, backend, feedback)
    _print_warnings(session.problem)
    console.print(_hierarchy(session.problem, session.robot, session.controller))
    from cartesio_cli import parts

    if realtime:
        session.attach(parts.WallClockPacing())
    if viewer:
        session.attach(parts.Viewer())
    if video is not None:
        session.attach(parts.Video(video))
    if snapshot is not None:
        session.attach(parts.Snapshot(snapshot))
    bag = None if no_record else (record or _default_bag(stack))
    if ros:
        from cartesio_cli.realtime.launch import CoreOptions
        from cartesio_cli.ros.server import ServerConfig

        config = ServerConfig(domain_id=domain_id, subnet=subnet, stack_dirs=stack_dirs)
        session.close()  # built to check the stack and print it: the loop runs in its process
        core = CoreOptions(
            stack, None, rate, backend, feedback, robot, record=bag, bag_storage=bag_storage,
            rt_cpu=rt_cpu, rt_priority=rt_priority,
        )  # fmt: skip
        _serve_ros(core, config, duration)
        return
    duration = 5.0 if duration is None else duration
    if web:
        from cartesio_cli.realtime.launch import CoreOptions

        session.close()  # built to check the stack and print it: the loop runs in its process
        core = CoreOptions(
            stack, None, rate, backend, feedback, robot, True, record=bag, bag_storage=bag_storage,
            rt_cpu=rt_cpu, rt_priority=rt_priority,
        )  # fmt: skip
        _run_with_web(core, web_host, web_port, duration)
        return
    if bag is not None:
        from cartesio_cli.record.recorder import BagRecording

        session.attach(BagRecording(bag, storage=bag_storage))
    with console.status(f"running {duration:g} s on the {backend} backend..."):
        stats = session.run(duration)
    _summary(session, stats, duration, rate)
    from cartesio_cli.backends.base import simulation_of

    if simulation_of(session.backend) is not None:
        _simulation_summary(session)
    for line in session.summaries():
        console.print(line)


def _default_bag(stack: Path) -> Path:
    from cartesio_cli.record import default_bag_path

    return Path(default_bag_path(stack))


def _serve_ros(core_options: Any, config: Any, duration: float | None) -> None:
    """Serve the ROS 2 API until Ctrl-C (or ``duration``): the loop in a control process of
    its own (which records the run), the ROS 2 bridge in this one."""
    from cartesio_cli.realtime.launch import CoreProcess
    from cartesio_cli.ros.server import serve_control_process

    def ready(server: Any) -> None:
        tasks = ", ".join(server.bridge.latest.tasks)
        console.print(
            f"[green]serving /cartesian[/] ({tasks}); control process {core.name} "
            f"(pid {core.pid}); Ctrl-C to stop"
        )

    core = CoreProcess(core_options).start()
    for line in core.ready.get("rt", []):
        console.print(f"real time: {line}")
    try:
        serve_control_process(core.name, config, duration, ready)
    finally:
        core.stop()
    _print_core_timing(core.timing)
    if core_options.record is not None:
        console.print(f"recording: {core_options.record}  (cartesio info {core_options.record})")


def _run_with_web(core_options: Any, host: str, port: int, duration: float) -> None:
    """Serve the 3-D page (this process) while the loop runs in real time in a control
    process of its own (which records the run)."""
    from cartesio_cli.client.connection import core_link
    from cartesio_cli.realtime.launch import CoreProcess
    from cartesio_cli.viz import start_web

    core = CoreProcess(core_options).start()
    try:
        with core_link(core.name) as link:
            page = start_web(link, host, port)
            console.print(f"web page: [bold]{page.url}[/] (Ctrl-C to stop)")
            try:
                page.wait(duration)
            except KeyboardInterrupt:
                pass
            finally:
                page.close()
    finally:
        core.stop()
    _print_core_timing(core.timing)
    if core_options.record is not None:
        console.print(f"recording: {core_options.record}  (cartesio info {core_options.record})")


def _print_core_timing(t: dict[str, Any] | None) -> None:
    """The control process's loop timing, as it reported it when it stopped."""
    if t:
        console.print(
            f"loop: {t['ticks']} ticks, period jitter RMS {t['jitter_rms'] * 1e3:.3f} ms "
            f"(p99 {t['jitter_p99'] * 1e3:.3f} ms), compute p50 {t['compute_p50'] * 1e6:.0f} µs "
            f"p99 {t['compute_p99'] * 1e6:.0f} µs, overruns {t['overruns']}"
        )


@app.command()
def examples(
    copy: Annotated[
        Path | None,
        typer.Option("--copy", help="Copy them into this folder, to edit.", parser=output_path),
    ] = None,
) -> None:
    """List the shipped robots, stacks and behaviours (usable by name: cartesio run panda)."""
    from cartesio_cli.shipped import shipped, shipped_root

    console.print(f"shipped with cartesio, in {shipped_root()}:")
    for folder, pattern in (("robots", "*.yaml"), ("stacks", "*.yaml"), ("behaviors", "*.py")):
        names = sorted(p.stem for p in shipped(folder).glob(pattern))
        console.print(f"  [bold]{folder}[/]: {', '.join(names)}")
    if copy is None:
        return
    import shutil

    folders = ("robots", "stacks", "behaviors")
    taken = [copy / f / p.name for f in folders for p in shipped(f).iterdir() if p.is_file()]
    existing = [p for p in taken if p.exists()]
    if existing:
        raise CartesioError(f"would overwrite {existing[0]} ({len(existing)} files exist)")
    try:
        for folder in folders:
            shutil.copytree(shipped(folder), copy / folder, dirs_exist_ok=True)
    except OSError as exc:
        raise CartesioError(f"cannot copy the examples: {exc}", file=copy) from None
    console.print(f"copied to {copy} (stacks name their robot as ../robots/<name>.yaml)")


app.add_typer(ros_app, name="ros")
app.command()(behave)
app.command()(repl)
app.command()(teleop)
register_record_commands(app)  # replay, diff, plot, info, recover


@app.callback()
def _options(
    debug: Annotated[
        bool,
        typer.Option(
            "--debug", help="Show the traceback of an internal error (or CARTESIO_DEBUG=1)."
        ),
    ] = False,
) -> None:
    """Cartesian control of redundant, floating-base robots from a YAML stack."""
    # --debug is taken off the command line (anywhere on it) by cartesio_cli.entry.run_app.


def main() -> None:
    """Console entry point: one line per error, never a traceback (see :mod:`entry`)."""
    run_app(app)


if __name__ == "__main__":
    main()
