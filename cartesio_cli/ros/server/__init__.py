"""The ROS 2 server: a controller's API on ROS 2.

The controller runs either in a control process of its own (the default of
``python -m cartesio_cli.ros.server``, :mod:`~cartesio_cli.ros.server.__main__`, and of
``cartesio run --ros``), reached through a :class:`~cartesio_cli.realtime.remote.CoreClient`,
or in a thread of this process (:class:`RealtimeRunner`, ``--threaded``). The server sees
only the runner API either way. Its threads: two ROS executors — the reference topics on an
events executor (node ``/cartesian_references``), services, reach actions and parameters on
node ``/cartesian`` — which only submit commands, and the publisher (snapshots -> messages).
:func:`serve` runs one until SIGINT/SIGTERM (or for a duration).

The threaded server takes any :class:`ServedSession` (a :class:`~cartesio_cli.session.Session`
is one): it needs the session's loop, robot and stack, not the composition root that built
them.
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.ros.names import NODE_NAME, STREAMS_NODE_NAME, check_task_name
from cartesio_cli.ros.node import RosNode
from cartesio_cli.runtime.loop import ControlLoop
from cartesio_cli.runtime.runner import RealtimeRunner, TimingSummary
from cartesio_cli.stack.problem import Problem
from cartesio_cli.stack.registry import Reference


class ServedSession(Protocol):
    """What the server needs of a session (:class:`~cartesio_cli.session.Session` has it)."""

    @property
    def loop(self) -> ControlLoop:
        """The control loop the server runs in its real-time thread."""
        ...

    @property
    def robot(self) -> RobotModel:
        """The robot model (for the TF tree)."""
        ...

    @property
    def problem(self) -> Problem:
        """The stack (its file is one a remote client may load again)."""
        ...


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
    """The ROS 2 API of one running controller (start, then stop; or use as a context).

    ``runner``: the loop, as a :class:`RealtimeRunner` this server starts and stops, or a
    :class:`~cartesio_cli.realtime.remote.CoreClient` of a control process that outlives it
    (build with :meth:`threaded` or :meth:`of_core`).
    """

    def __init__(
        self,
        runner: Any,
        robot: RobotModel,
        stack: Path | None,
        config: ServerConfig | None = None,
    ) -> None:
        self.config = config or ServerConfig()
        self.config.check(1.0 / runner.loop.dt)
        self.runner = runner
        self.robot = robot
        self.stack = stack
        self.owns_loop = isinstance(runner, RealtimeRunner)
        self.ros: RosNode | None = None
        self._parts: list[Any] = []
        self._timers: list[Any] = []

    @classmethod
    def threaded(
        cls, session: ServedSession, config: ServerConfig | None = None
    ) -> CartesianServer:
        """A server that runs ``session``'s loop in a thread of this process."""
        config = config or ServerConfig()
        loop_rate = 1.0 / session.loop.dt
        config.check(loop_rate)
        for name in session.loop.controller.get_task_list():
            check_task_name(name)
        every = 1
        if config.publish_rate is not None:
            every = max(1, round(loop_rate / config.publish_rate))
        runner = RealtimeRunner(session.loop, snapshot_every=every)
        return cls(runner, session.robot, session.problem.source, config)

    @classmethod
    def of_core(cls, client: Any, config: ServerConfig | None = None) -> CartesianServer:
        """A server for the control process ``client`` is connected to (it publishes every
        tick; ``publish_rate`` thins the solution topic here)."""
        latest = client.latest
        for name in latest.tasks:
            check_task_name(name)
        stack = Path(client.loop.stack) if client.loop.stack else None
        return cls(client, client.loop.robot, stack, config)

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
        if self.owns_loop:
            self.runner.start()
        policy = StackPolicy.of([self.stack], config.stack_dirs)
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
        self.publisher = SnapshotPublisher(node, self.bridge, rates, TfTree(self.robot))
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
        if self.owns_loop:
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
    target: ServedSession | CartesianServer,
    config: ServerConfig | None = None,
    duration: float | None = None,
    on_ready: Callable[[CartesianServer], None] | None = None,
    prepare: Callable[[CartesianServer], None] | None = None,
) -> TimingSummary:
    """Serve on ROS 2 until SIGINT/SIGTERM (or ``duration`` s); clean shutdown.

    ``target``: a server (e.g. :meth:`CartesianServer.of_core`), or a session to serve in a
    thread of this process (:meth:`CartesianServer.threaded` with ``config``).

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
    server = (
        target if isinstance(target, CartesianServer) else CartesianServer.threaded(target, config)
    )
    if prepare is not None:
        prepare(server)
    # A thread waiting for the GIL gets it after at most the switch interval (5 ms by
    # default): far too long for a 1 kHz loop sharing the process with the ROS threads, and
    # for a bridge whose reader, executors and publisher pass each reference along in turn.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, server.runner.loop.dt / 5))
    try:
        server.start()
        # Everything built so far (rclpy, the robot model, the endpoints) lives as long as
        # the server: frozen, out of the collector's way, a full collection takes ~0.1 ms
        # instead of ~40 (measured in the bridge).
        gc.collect()
        gc.freeze()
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
        gc.unfreeze()
        sys.setswitchinterval(switch)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if error is not None:
        raise CartesioError(f"the control loop stopped: {type(error).__name__}: {error}")
    return summary


def serve_control_process(
    name: str,
    config: ServerConfig | None = None,
    duration: float | None = None,
    on_ready: Callable[[CartesianServer], None] | None = None,
) -> TimingSummary:
    """Be the ROS 2 bridge of the running control process ``name`` (see :func:`serve`): its
    API on ROS 2 until SIGINT/SIGTERM (or ``duration`` s); the loop keeps running after."""
    from cartesio_cli.realtime.remote import CoreClient

    client = CoreClient(name, source="ros")
    try:
        return serve(CartesianServer.of_core(client, config), None, duration, on_ready)
    finally:
        client.close()
