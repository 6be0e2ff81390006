"""The control process's loop: a session's controller on absolute deadlines, its API served
through shared memory to clients in other processes.

The loop thread does no I/O: each tick it drains every client's command queue, ticks the
:class:`~cartesio_cli.runtime.loop.ControlLoop`, copies the snapshot into the broadcast ring
and the command outcomes after it, then sleeps until the next deadline. One other thread, the
*doorman*, blocks on the socket (so it holds no lock and takes no time from the loop): it
welcomes new clients and notices the ones that left. A third thread prepares the rare slow
commands (``load_controller`` reading a stack file) off the loop.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import json
import os
import selectors
import socket
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.planning import InlinePlanner, ThreadPlanner
from cartesio_cli.realtime import protocol
from cartesio_cli.realtime.protocol import STATUS
from cartesio_cli.realtime.shm import BroadcastRing, ByteQueue, Segment
from cartesio_cli.record.layout import Layout, RowEncoder, StringTable, layout_for
from cartesio_cli.ros.bridge import jsonable
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.loop import ControlLoop
from cartesio_cli.runtime.runner import TimingStats
from cartesio_cli.runtime.snapshot import take_snapshot
from cartesio_cli.session import Session
from cartesio_cli.validation import quote

MAX_CLIENTS = 64
COMMANDS_PER_CLIENT_TICK = 16  # a flooding client cannot take a whole tick
LARGE_MESSAGE = 1024  # bytes: longer commands are parsed and checked off the loop thread
# Reference streams: of several queued for one task in one tick, only the newest is applied
# (the others would be replaced within the same tick anyway).
STREAMED = frozenset({"set_velocity_reference", "set_pose_reference", "set_position_reference"})
GC_IDLE = 0.5  # collect the youngest generation only with this share of the period left


@dataclass
class ClientLink:
    """One connected client: its socket, its command queue and its tag."""

    id: int
    source: str
    sock: socket.socket
    queue: ByteQueue
    gone: bool = False


@dataclass
class Catalog:
    """What a joining client needs to read the ring from ``start`` on (replaced whole)."""

    start: int
    layout: dict[str, Any]
    strings: dict[int, str] = field(default_factory=dict)


def command_of(message: bytes, source: str) -> tuple[Any, Command]:
    """The request id and the :class:`Command` of a queued message (``ValueError`` if it is
    not a JSON object); the command is checked later, by :meth:`Command.validate`.

    Its ``source`` tag (the face that sent it, for recordings) is the message's when that is
    a short printable name, else the client's (``source``)."""
    data = json.loads(message)
    if not isinstance(data, dict):
        raise ValueError("a command must be a JSON object")
    method: Any = data.get("method")  # validate() names a non-string one
    task: Any = data.get("task")
    tag = data.get("source")
    if isinstance(tag, str) and 0 < len(tag) <= 64 and tag.isprintable():
        source = tag
    return data.get("id"), Command(method, task, data.get("args", {}), source)


def _request_id(message: bytes) -> Any:
    """The ``id`` of a command message, or None (it is answered to its sender by that id)."""
    try:
        data = json.loads(message)
    except (ValueError, UnicodeDecodeError):
        return None
    return data.get("id") if isinstance(data, dict) else None


def _stream(command: Command) -> tuple[str, str] | None:
    """The stream a command belongs to (task, method), or None if it is not a stream's."""
    if (
        isinstance(command.method, str)
        and command.method in STREAMED
        and isinstance(command.task, str)
    ):
        return command.task, str(command.method)
    return None


def _absolute(path: str | Path | None) -> str:
    return str(Path(path).resolve()) if path else ""


def robot_description(session: Session) -> dict[str, Any]:
    """How a client builds the same robot model: the robot file, or the URDF flags."""
    config = session.robot.config
    if config.source is not None:
        return {"robot_file": str(Path(config.source).resolve())}
    return {
        "urdf": str(Path(config.urdf).resolve()),
        "srdf": str(Path(config.srdf).resolve()) if config.srdf else None,
        "floating_base": config.floating_base,
        "home": config.home,
    }


class ControlCore:
    """Runs a session's loop at its rate and serves it to client processes (see module doc).

    ``name`` is the address clients use; ``slots`` the ring's length (4 s of snapshots at
    1 kHz by default: a reader may stall that long without losing one); ``frames``: links
    whose world poses every snapshot carries.
    """

    def __init__(
        self, session: Session, name: str, slots: int = 4096, frames: tuple[str, ...] = ()
    ) -> None:
        self.session = session
        self.loop = session.loop
        self.name = name
        self.frames = frames  # link poses in every snapshot (the recorder part reads them too)
        self.timing = TimingStats(self.loop.dt, 100_000)
        self.running = False
        self._sinks: list[Callable[[ControlLoop, float], None]] = []
        self._clients: list[ClientLink] = []
        self._joining: collections.deque[ClientLink] = collections.deque()
        self._done: collections.deque[tuple[int, Any, Future[Any]]] = collections.deque()
        self._next_client = 1
        self._stop = threading.Event()
        self.strings = StringTable(self._new_string)  # shared with a recorder's rows
        self.row_tick = -1  # the tick :attr:`row` holds (a recorder copies it)
        self.loop.robot.update(self.loop.q)
        first = take_snapshot(self.loop, 0.0, frames)
        layout = layout_for(self.loop, first)
        self.ring = BroadcastRing.create(slots, max(2 * layout.width, 1024))
        self._catalog = Catalog(0, layout.to_dict())
        self._use_layout(layout)
        self._controller_id = id(self.loop.controller)
        self._fits = True  # the running controller's snapshots fit the ring's slots
        self._row = np.zeros(self.ring.payload_floats)
        self.row: np.ndarray = self._row[:0]  # the last tick's row, as published
        self._publish(time.perf_counter())
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self._listener.bind(protocol.address(name))
        except OSError:
            self._listener.close()
            self.ring.close()
            raise CartesioError(
                f"a control process named '{name}' is already running on this host"
            ) from None
        self._listener.listen(16)
        self._preparer = ThreadPoolExecutor(1, thread_name_prefix="cartesio-prepare")
        self._doorman = threading.Thread(target=self._serve_doors, name="cartesio-doorman")
        status = self.ring.status
        status[STATUS["pid"]] = os.getpid()

    # ------------------------------------------------------------------ layout and strings
    # The catalog changes before the event that announces it is committed: a client welcomed
    # in between starts at that event, or has the change already (reading it twice is harmless).
    def _new_string(self, code: int, text: str) -> None:
        strings = dict(self._catalog.strings)
        strings[code] = text
        self._catalog = Catalog(self.ring.written, self._catalog.layout, strings)
        self.ring.put_event(protocol.event("string", code=code, text=text))

    def _use_layout(self, layout: Layout) -> None:
        if layout.width > self.ring.payload_floats:
            raise CartesioError(
                f"a snapshot needs {layout.width} floats, more than the ring's slots hold "
                f"({self.ring.payload_floats}): the new controller has too many tasks"
            )
        self._encoder = RowEncoder(layout, self.strings)
        self.layout = layout
        data = layout.to_dict()
        self._catalog = Catalog(self.ring.written, data, dict(self._catalog.strings))
        self.ring.put_event(protocol.event("layout", layout=data))

    def _publish(self, started: float) -> None:
        """The tick's row into the ring, written straight from the loop's state (a
        :class:`Snapshot` is built only to check the layout after a controller swap), then
        the sinks."""
        loop = self.loop
        if id(loop.controller) != self._controller_id:  # tasks may differ: a new layout?
            self._controller_id = id(loop.controller)
            self._fits = True
            snapshot = take_snapshot(loop, loop.last_compute_time, self.frames, started)
            if not self._encoder.matches(snapshot):
                version = self.layout.version + 1
                try:
                    self._use_layout(layout_for(loop, snapshot, version=version))
                except CartesioError as exc:  # too wide for the ring: the loop goes on
                    loop.faults.record("snapshot layout", exc)
                    self._fits = False
        if not self._fits:
            return  # this controller's snapshots do not fit the ring (a fault says so)
        row = self.row = self._row[: self.layout.width]
        self._encoder.encode_live(loop, started, row)
        self.row_tick = loop.ticks
        self.ring.put_row(row)
        for sink in self._sinks:
            sink(loop, started)

    def add_sink(self, sink: Callable[[ControlLoop, float], None]) -> None:
        """Call ``sink(loop, started)`` on the loop thread after each tick that began at
        ``started`` (must not block)."""
        self._sinks.append(sink)

    # ------------------------------------------------------------------ doorman thread
    def _serve_doors(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self._listener, selectors.EVENT_READ)
        by_socket: dict[socket.socket, ClientLink] = {}
        while not self._stop.is_set():
            for key, _ in selector.select(timeout=0.1):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                if sock is self._listener:
                    client = self._welcome()
                    if client is not None:
                        by_socket[client.sock] = client
                        selector.register(client.sock, selectors.EVENT_READ)
                    continue
                client = by_socket.pop(sock)
                selector.unregister(sock)
                client.gone = True  # the loop drops it at its next tick
        selector.close()
        for sock in list(by_socket):
            sock.close()

    def _welcome(self) -> ClientLink | None:
        try:
            sock, _ = self._listener.accept()
        except OSError:
            return None
        fds: list[int] = []
        try:
            sock.settimeout(protocol.HANDSHAKE_TIMEOUT)
            hello, fds = protocol.receive(sock)
            if len(fds) != 1 or len(self._clients) + len(self._joining) >= MAX_CLIENTS:
                raise ValueError("a hello needs exactly one command queue, and a free place")
            source = str(hello.get("source", "client"))[:64]
            queue = ByteQueue(Segment.from_fd(fds.pop()))
            client = ClientLink(self._next_client, source, sock, queue)
            self._next_client += 1
            written = self.ring.written  # before the catalog: see _new_string
            catalog = self._catalog
            welcome = {
                "client": client.id,
                "name": self.name,
                "pid": os.getpid(),
                "dt": self.loop.dt,
                "stack": _absolute(self.session.problem.source),
                "robot": robot_description(self.session),
                "joint_names": list(self.loop.robot.joint_names),
                "start": max(written, catalog.start),
                "layout": catalog.layout,
                "strings": {str(k): v for k, v in catalog.strings.items()},
            }
            protocol.send(sock, welcome, (self.ring.fd,))
            sock.settimeout(None)
        except (OSError, ValueError, ConnectionError):
            for fd in fds:
                os.close(fd)
            sock.close()
            return None
        self._joining.append(client)
        return client

    # ------------------------------------------------------------------ loop thread
    def _take_commands(self) -> None:
        while self._joining:
            self._clients.append(self._joining.popleft())
        for client in list(self._clients):
            if client.gone:
                self._clients.remove(client)
                client.queue.close()
                continue
            messages = client.queue.get_all(COMMANDS_PER_CLIENT_TICK)
            for message in [m for m in messages if len(m) > LARGE_MESSAGE]:
                self._take_large(client, message)
            batch = [self._parse(client, m) for m in messages if len(m) <= LARGE_MESSAGE]
            latest = {_stream(item[1]): i for i, item in enumerate(batch) if item is not None}
            for i, item in enumerate(batch):
                if item is None:
                    continue
                request, command = item
                if _stream(command) is not None and latest[_stream(command)] != i:
                    self._reply(client.id, request, True)  # superseded in this very tick
                else:
                    self._take(client, request, command)
        self.ring.status[STATUS["clients"]] = len(self._clients)

    def _parse(self, client: ClientLink, message: bytes) -> tuple[Any, Command] | None:
        try:
            return command_of(message, client.source)
        except (ValueError, UnicodeDecodeError) as exc:
            reason = f"malformed command: {quote(str(exc), 200)}"
            self._refuse(client.id, _request_id(message), reason)
            return None

    def _take_large(self, client: ClientLink, message: bytes) -> None:
        """Parse, check and prepare a large command (many waypoints, a long posture) in the
        preparer thread — a megabyte of JSON takes milliseconds, never the loop's; only the
        loop thread writes the ring, so the outcome comes back through :attr:`_done`."""

        def prepare() -> None:
            request: Any = None
            try:
                request, command = command_of(message, client.source)
                applied = self.loop.commands.submit(command)
            except Exception as exc:  # malformed or refused: answered like any command
                if isinstance(exc, ValueError | UnicodeDecodeError):
                    exc = CartesioError(f"malformed command: {quote(str(exc), 200)}")
                failed: Future[Any] = Future()
                failed.set_exception(exc)
                self._done.append((client.id, request, failed))
                return
            applied.add_done_callback(lambda f: self._done.append((client.id, request, f)))

        self._preparer.submit(prepare)

    def _take(self, client: ClientLink, request: Any, command: Command) -> None:
        if command.method == "load_controller" and command.args.get("stack"):
            future = self._preparer.submit(self.loop.commands.submit, command)
            future.add_done_callback(lambda f: self._submitted(client.id, request, f))
            return
        try:
            applied = self.loop.commands.submit(command)
        except CartesioError as exc:
            self._refuse(client.id, request, exc.format())
            return
        except Exception as exc:  # malformed input that broke a rule: refuse, never raise
            self._refuse(client.id, request, f"command refused: {type(exc).__name__}: {exc}")
            return
        applied.add_done_callback(lambda f: self._done.append((client.id, request, f)))

    def _submitted(self, client: int, request: Any, prepared: Future[Future[Any]]) -> None:
        try:
            applied = prepared.result()
        except Exception as exc:
            failed: Future[Any] = Future()
            failed.set_exception(exc)
            self._done.append((client, request, failed))
            return
        applied.add_done_callback(lambda f: self._done.append((client, request, f)))

    def _refuse(self, client: int, request: Any, message: str) -> None:
        self.ring.status[STATUS["rejected"]] += 1
        self._reply(client, request, False, error=message)

    def _reply(
        self, client: int, request: Any, ok: bool, value: Any = None, error: str = ""
    ) -> None:
        if not isinstance(request, int | str):
            request = None
        payload = protocol.event(
            "reply",
            client=client,
            id=request,
            ok=ok,
            value=jsonable(value),
            error=error,
            tick=self.loop.ticks,
        )
        if not self.ring.put_event(payload):
            self.ring.put_event(
                protocol.event(
                    "reply", client=client, id=request, ok=False, error="reply too large"
                )
            )

    def _send_replies(self) -> None:
        while self._done:
            client, request, future = self._done.popleft()
            if future.cancelled():
                continue
            error = future.exception()
            if error is None:
                self._reply(client, request, True, future.result())
            else:
                message = error.format() if isinstance(error, CartesioError) else str(error)
                self._refuse(client, request, message)

    def _wake_clients(self) -> None:
        """One byte on each client's socket: its reader sleeps in ``recv`` until a tick has
        published (no polling); a client that does not read only loses wake-ups."""
        for client in self._clients:
            with contextlib.suppress(OSError):  # a full buffer, or gone: never wait for it
                client.sock.send(b"\x01", socket.MSG_DONTWAIT)

    def _account(self, start: float, busy: float) -> None:
        loop, status = self.loop, self.ring.status
        if loop.faults.count != status[STATUS["faults"]]:
            self.ring.put_event(protocol.event("fault", text=loop.faults.last or ""))
        self.timing.record(start, loop.last_compute_time, busy)
        status[STATUS["ticks"]] = loop.ticks
        status[STATUS["overruns"]] = self.timing.overruns
        status[STATUS["faults"]] = loop.faults.count
        status[STATUS["position_violations"]] = loop.stats.position_violations
        status[STATUS["velocity_violations"]] = loop.stats.velocity_violations

    def run(
        self, duration: float | None = None, on_ready: Callable[[], None] | None = None
    ) -> None:
        """Serve until :meth:`stop` (or ``duration`` seconds), then release everything.

        The garbage collector is frozen after start-up and only the youngest generation is
        collected, in the idle part of a period.
        """
        loop, ring, period = self.loop, self.ring, self.loop.dt
        planner = ThreadPlanner()
        loop.use_planner(planner)
        loop.controller.driver = None
        self._doorman.start()
        self.running = True
        # The preparer may hold the GIL for a large command: the loop gets it back within a
        # tenth of a period (the default switch interval is 5 ms).
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, period / 10))
        gc.collect()
        gc.freeze()
        gc.disable()
        if on_ready is not None:
            on_ready()
        ticks = 0 if duration is None else int(round(duration / period))
        epoch = time.perf_counter()
        deadline = epoch
        try:
            while not self._stop.is_set() and (duration is None or loop.ticks < ticks):
                start = time.perf_counter()
                ring.status[STATUS["beat_ns"]] = time.monotonic_ns()
                self._take_commands()
                loop.tick()
                self._publish(start)
                self._send_replies()
                self._wake_clients()
                self._account(start, time.perf_counter() - start)
                deadline += period
                remaining = deadline - time.perf_counter()
                if remaining > GC_IDLE * period and gc.get_count()[0] > 200:
                    gc.collect(0)
                    remaining = deadline - time.perf_counter()
                if remaining > 0:
                    time.sleep(remaining)
                elif remaining < -period:
                    deadline = time.perf_counter()  # a whole period late: no burst to catch up
        finally:
            sys.setswitchinterval(switch)
            gc.enable()
            gc.unfreeze()
            self.running = False
            ring.status[STATUS["stopped"]] = 1
            ring.put_event(protocol.event("bye"))
            self.close(planner)

    def stop(self) -> None:
        """Ask the loop to end after its current tick (any thread, or a signal handler)."""
        self._stop.set()

    def close(self, planner: ThreadPlanner | None = None) -> None:
        """Let the clients go and release the sockets (the ring is freed with its holders)."""
        self._stop.set()
        if self._doorman.is_alive():
            self._doorman.join(2.0)
        self._listener.close()
        self._preparer.shutdown(wait=False, cancel_futures=True)
        if planner is not None:
            planner.close()
            self.loop.use_planner(InlinePlanner())
        for client in self._clients + list(self._joining):
            client.sock.close()
        self._clients.clear()
