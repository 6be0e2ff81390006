"""The ROS 2 server: a session's controller in its real-time thread, its API on ROS 2.

Four threads: the control loop (:class:`RealtimeRunner`, fixed rate), two ROS executors —
the reference topics on an events executor (node ``/cartesian_references``), services, reach
actions and parameters on node ``/cartesian`` — which only submit commands, and the
publisher (snapshots -> messages). :func:`serve` runs one until SIGINT/SIGTERM (or for a
duration); ``python -m cartesio_cli.ros.server STACK`` does it from the command line.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import typer

from cartesio_cli.cli_options import (
    MAX_RATE,
    MAX_SECONDS,
    BackendOpt,
    DomainOpt,
    PlayTargetsOpt,
    RateOpt,
    RobotOpt,
    StackArg,
    StackDirOpt,
    SubnetOpt,
    number_in,
    stack_folders,
)
from cartesio_cli.entry import run_app
from cartesio_cli.errors import CartesioError
from cartesio_cli.ros.names import NODE_NAME, STREAMS_NODE_NAME, check_task_name
from cartesio_cli.ros.node import RosNode
from cartesio_cli.runtime.runner import RealtimeRunner, TimingSummary
from cartesio_cli.session import RobotSource, Session
from cartesio_cli.stack.registry import Reference


@dataclass(frozen=True)
class ServerConfig:
    """Where and how often the server talks (rates in Hz; ``None``: every control tick)."""

    domain_id: int | None = None
    subnet: bool = False
    publish_rate: float | None = None  # solution
    tf_rate: float = 100.0
    state_rate: float = 100.0
    task_rate: float = 100.0  # current_reference, task_error, com_position
    heartbeat_rate: float = 2.0
    # Folders whose stack files remote clients may load (besides the started stack).
    stack_dirs: tuple[Path, ...] = ()

    def check(self, loop_rate: float) -> None:
        """Every rate positive and no faster than the loop."""
        for name in ("publish_rate", "tf_rate", "state_rate", "task_rate", "heartbeat_rate"):
            value = getattr(self, name)
            if value is None:
                continue
            if not value > 0:
                raise CartesioError(f"{name} must be positive, got {value}")
            if value > loop_rate * (1 + 1e-9) and name != "heartbeat_rate":
                raise CartesioError(f"{name} {value:g} Hz is above the loop rate {loop_rate:g} Hz")


class CartesianServer:
    """The ROS 2 API of one running controller (start, then stop; or use as a context)."""

    def __init__(self, session: Session, config: ServerConfig | None = None) -> None:
        self.session = session
        self.config = config or ServerConfig()
        loop_rate = 1.0 / session.loop.dt
        self.config.check(loop_rate)
        for name in session.controller.get_task_list():
            check_task_name(name)
        every = 1
        if self.config.publish_rate is not None:
            every = max(1, round(loop_rate / self.config.publish_rate))
        self.runner = RealtimeRunner(session.loop, snapshot_every=every)
        self.ros: RosNode | None = None
        self._parts: list[Any] = []
        self._timers: list[Any] = []

    def start(self) -> None:
        """Start the loop, create the node with the whole API, start publishing."""
        # Imported here: the rest of cartesio must work without ROS installed.
        from cartesio_cli.ros.env import import_rclpy

        import_rclpy()  # one clear error if ROS 2 is missing
        from cartesio_cli.ros.bridge import LoopBridge, StackPolicy
        from cartesio_cli.ros.endpoints import GlobalEndpoints, TaskEndpoints
        from cartesio_cli.ros.guard import GuardedParameterService
        from cartesio_cli.ros.parameters import TaskParameters
        from cartesio_cli.ros.publishers import Rates, SnapshotPublisher
        from cartesio_cli.ros.reach import ReachServer
        from cartesio_cli.ros.tf import TfTree

        config = self.config
        self.ros = RosNode(
            NODE_NAME,
            domain_id=config.domain_id,
            subnet=config.subnet,
            start_parameter_services=False,  # rclpy's would die of a malformed parameter
        )
        node = self.ros.node
        GuardedParameterService(node)
        streams = self.ros.add_node(STREAMS_NODE_NAME, events=True, enable_rosout=False)
        self.runner.start()
        policy = StackPolicy.of([self.session.problem.source], config.stack_dirs)
        self.bridge = LoopBridge(self.runner, stacks=policy)
        tasks = self.bridge.latest.tasks.values()
        self.endpoints = [TaskEndpoints(node, self.bridge, t, streams) for t in tasks]
        self.global_endpoints = GlobalEndpoints(node, self.bridge)
        posed = [t.name for t in tasks if t.reference_kind is Reference.POSE]
        self.reach = [ReachServer(node, self.bridge, name) for name in posed]
        self.parameters = TaskParameters(node, self.bridge)
        self._timers.append(node.create_timer(0.2, self.parameters.sync))
        rates = Rates(
            solution=config.publish_rate,
            tf=config.tf_rate,
            state=config.state_rate,
            tasks=config.task_rate,
            heartbeat=config.heartbeat_rate,
        )
        self.publisher = SnapshotPublisher(node, self.bridge, rates, TfTree(self.session.robot))
        self.publisher.start()
        self.ros.start()

    def stop(self) -> TimingSummary:
        """Stop publishing, destroy the node, stop the loop; the loop's timing summary."""
        if getattr(self, "publisher", None) is not None:
            self.publisher.stop()
        for reach in getattr(self, "reach", []):
            reach.destroy()
        if self.ros is not None:
            self.ros.close()
            self.ros = None
        self.runner.stop()
        return self.runner.timing.summary()

    @property
    def running(self) -> bool:
        """Whether the control loop is alive."""
        return self.runner.running

    def __enter__(self) -> CartesianServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve(
    session: Session,
    config: ServerConfig | None = None,
    duration: float | None = None,
    on_ready: Callable[[CartesianServer], None] | None = None,
    prepare: Callable[[CartesianServer], None] | None = None,
) -> TimingSummary:
    """Serve ``session`` on ROS 2 until SIGINT/SIGTERM (or ``duration`` s); clean shutdown.

    ``prepare(server)`` runs before the loop starts (e.g. to attach a recorder to
    ``server.runner``); ``on_ready(server)`` once it serves.

    Raises :class:`CartesioError` if the control loop dies. Signal handlers are installed
    only when called from the main thread (and restored afterwards).
    """
    stop = threading.Event()
    previous: dict[signal.Signals, Any] = {}

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    server = CartesianServer(session, config)
    if prepare is not None:
        prepare(server)
    # A thread waiting for the GIL gets it after at most the switch interval (5 ms by
    # default): far too long for a 1 kHz loop sharing the process with the ROS threads.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, session.loop.dt / 5))
    try:
        server.start()
        if on_ready is not None:
            on_ready(server)
        end = None if duration is None else time.monotonic() + duration
        while not stop.is_set() and server.running:
            remaining = 0.2 if end is None else min(0.2, end - time.monotonic())
            if remaining <= 0:
                break
            stop.wait(remaining)
        error = server.runner.error
    finally:
        summary = server.stop()
        sys.setswitchinterval(switch)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if error is not None:
        raise CartesioError(f"the control loop stopped: {type(error).__name__}: {error}")
    return summary


# ---------------------------------------------------------------------- command line
def _print_ready(server: CartesianServer) -> None:
    import os

    tasks = list(server.bridge.latest.tasks)
    print(
        f"cartesio ROS 2 server ready: {len(tasks)} tasks ({', '.join(tasks)}), "
        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
        f"discovery {os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}",
        flush=True,
    )


def run_server(
    stack: StackArg,
    rate: RateOpt = 1000.0,
    duration: Annotated[
        float | None,
        typer.Option(
            help="Stop after this many seconds (default: on SIGINT).",
            parser=number_in(0, MAX_SECONDS, low_open=True, unit="s"),
        ),
    ] = None,
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    publish_rate: Annotated[
        float | None,
        typer.Option(
            help="solution rate, Hz (default: every tick).",
            parser=number_in(0, MAX_RATE, low_open=True, unit="Hz"),
        ),
    ] = None,
    tf_rate: Annotated[
        float,
        typer.Option(help="/tf rate, Hz.", parser=number_in(0, MAX_RATE, low_open=True)),
    ] = 100.0,
    state_rate: Annotated[
        float,
        typer.Option(
            help="state and task topics rate, Hz.", parser=number_in(0, MAX_RATE, low_open=True)
        ),
    ] = 100.0,
    backend: BackendOpt = "kinematic",
    robot: RobotOpt = None,
    play_targets: PlayTargetsOpt = False,
    stack_dir: StackDirOpt = None,
) -> None:
    """Serve a stack's controller on ROS 2 (the server side of ``cartesio run --ros``)."""
    session = Session.build(stack, RobotSource(robot_file=robot), rate, backend)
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
