"""A client of a control process: the runner API (:class:`~cartesio_cli.runtime.runner.
RealtimeRunner`'s) over shared memory, so the ROS bridge, the REPL or a recorder run the same
code whether the loop is a thread of theirs or another process.

One reader thread follows the broadcast ring. It keeps each tick's row as it came and hands
the joint solution straight to the solution sinks (the ROS bridge publishes it from there);
a row becomes a :class:`~cartesio_cli.runtime.snapshot.Snapshot` only when someone asks:
:attr:`CoreClient.latest` (decoded once per row, on first use) and the subscribers whose
``wants(tick)`` says so. Decoding every row at 1 kHz cost the bridge more than everything
else it does, and delayed the solution behind it. The reader also completes the futures of
this client's commands from their replies, and watches the socket: the loop sends a byte on
it after each tick (the reader sleeps in ``recv`` until then: no polling), and when the
control process ends, for any reason, the socket closes and :attr:`CoreClient.error` says so
at once.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import queue
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cartesio_cli.errors import CartesioError
from cartesio_cli.realtime import protocol
from cartesio_cli.realtime.protocol import STATUS
from cartesio_cli.realtime.shm import BroadcastRing, ByteQueue, Segment
from cartesio_cli.record.layout import Layout, RowDecoder
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.runner import TimingStats
from cartesio_cli.runtime.snapshot import Snapshot

if TYPE_CHECKING:
    from cartesio_cli.robot.model import RobotModel

LIVENESS_CHECK = 0.02  # s the reader waits for a tick's signal before it looks again

#: ``sink(tick, q, v)``: a tick's joint solution, called on the reader thread (must not block;
#: the arrays are read-only views of the row's private copy, which the snapshot decodes too).
SolutionSink = Callable[[int, np.ndarray, np.ndarray], None]
#: Most rows of one backlog whose solution still reaches the sinks, the newest ones (after a
#: stall of the reader: the older ones would only delay the newest, stamped as if fresh).
SOLUTION_CATCH_UP = 10


@dataclass(frozen=True)
class LoopCounters:
    """The loop's limit-violation counters (as :class:`~cartesio_cli.runtime.loop.RunStats`
    has them)."""

    position_violations: int
    velocity_violations: int


@dataclass(frozen=True)
class FaultCounters:
    """How many faults the loop recorded, and the last one's message."""

    count: int
    last: str


class LoopView:
    """What clients read of the remote loop (the attributes of a ``ControlLoop`` they use)."""

    def __init__(self, client: CoreClient, welcome: dict[str, Any]) -> None:
        self._client = client
        self.dt = float(welcome["dt"])
        self.stack = str(welcome.get("stack") or "")
        self._robot_description = dict(welcome.get("robot") or {})
        self._robot: RobotModel | None = None
        self.last_fault = ""

    @property
    def ticks(self) -> int:
        """Ticks the loop has run."""
        return int(self._client.status("ticks"))

    @property
    def stats(self) -> LoopCounters:
        """Limit violations so far."""
        status = self._client.status
        return LoopCounters(int(status("position_violations")), int(status("velocity_violations")))

    @property
    def faults(self) -> FaultCounters:
        """Faults so far."""
        return FaultCounters(int(self._client.status("faults")), self.last_fault)

    @property
    def robot(self) -> RobotModel:
        """The robot model, built here from the description the control process gave."""
        if self._robot is None:
            from cartesio_cli.robot.model import RobotModel
            from cartesio_cli.robot.source import RobotSource
            from cartesio_cli.stack.loader import load_problem

            d = self._robot_description
            source = RobotSource(
                robot_file=Path(d["robot_file"]) if d.get("robot_file") else None,
                urdf=d.get("urdf"),
                srdf=d.get("srdf"),
                floating_base=bool(d.get("floating_base", False)),
                home=d.get("home"),
            )
            problem = load_problem(self.stack) if self.stack else None
            self._robot = RobotModel(source.config(problem))
        return self._robot


class CoreClient:
    """A connection to the control process ``name`` (see the module docstring).

    ``source`` tags this client's commands in recordings (``ros``, ``repl``...), unless a
    command carries its own (one client can serve several faces of a process).
    """

    def __init__(self, name: str, source: str = "client", timeout: float = 5.0) -> None:
        self.name = name
        self.source = source
        self.frames: tuple[str, ...] = ()
        self.error: BaseException | None = None
        # The newest row, its layout and (once asked for) its snapshot, replaced as a whole:
        # any thread may decode it, none waits for another.
        self._newest: list[Any] = [None, None, None]
        self._row_tick = -1
        self.callback_errors = 0  # sinks and ``wants`` that raised (they never stop the reader)
        self.last_callback_error = ""
        self._queue = ByteQueue.create()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._sock.settimeout(timeout)
        try:
            self._sock.connect(protocol.address(name))
            protocol.send(self._sock, {"source": source}, (self._queue.fd,))
            welcome, fds = protocol.receive(self._sock)
        except (OSError, ValueError, ConnectionError) as exc:
            self._sock.close()
            self._queue.close()
            raise CartesioError(
                f"no control process named '{name}' answers on this host ({exc})"
            ) from None
        self._sock.settimeout(LIVENESS_CHECK)
        self.ring = BroadcastRing(Segment.from_fd(fds[0]))
        self.id = int(welcome["client"])
        self.pid = int(welcome["pid"])
        self.loop = LoopView(self, welcome)
        self.timing = TimingStats(self.loop.dt, 10_000)
        self._strings = {int(k): str(v) for k, v in welcome["strings"].items()}
        self._decoder = RowDecoder(
            Layout.from_dict(welcome["layout"]), self._strings, list(welcome["joint_names"])
        )
        self._reader = self.ring.reader()
        self._reader.next = int(welcome["start"])
        self._ids = itertools.count(1)
        self._pending: dict[int, Future[Any]] = {}
        self._lock = threading.Lock()
        self._published = threading.Condition()
        self._subscribers: list[tuple[queue.Queue[Snapshot], Callable[[int], bool] | None]] = []
        self._solution_sinks: list[SolutionSink] = []
        self._stop = threading.Event()
        self._last_index = -2  # of the last ring record (row or event) read
        self._thread = threading.Thread(
            target=self._follow, name="cartesio-core-reader", daemon=True
        )
        self._thread.start()
        if self.wait_for_tick(0, timeout) is None:
            self.close()
            raise CartesioError(f"the control process '{name}' publishes no state")

    # ------------------------------------------------------------------ runner API
    @property
    def running(self) -> bool:
        """Whether the control process is alive and its loop runs."""
        return self.error is None and not self._stop.is_set()

    @property
    def dropped(self) -> int:
        """Ring records this client missed (it fell more than a ring behind)."""
        return self._reader.lost

    def status(self, key: str) -> int:
        """One of the loop's status counters (:data:`~cartesio_cli.realtime.protocol.STATUS`)."""
        return int(self.ring.status[STATUS[key]])

    def submit(self, command: Command) -> Future[Any]:
        """Send a command; its future completes when the loop has applied it.

        Checked here first (a malformed command raises at once and never travels).
        """
        if self.error is not None:
            raise CartesioError(f"the control loop stopped: {self.error}")
        command.validate()
        with self._lock:
            request = next(self._ids)
            message = {
                "id": request,
                "method": command.method,
                "task": command.task,
                "args": command.args,
                "source": command.source if command.source != "api" else self.source,
            }
            try:
                data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
            except (TypeError, ValueError) as exc:
                raise CartesioError(
                    f"command '{command.method}' is not plain data: {exc}"
                ) from None
            future: Future[Any] = Future()
            self._pending[request] = future
            if not self._queue.put(data):
                del self._pending[request]
                too_big = len(data) > self._queue.max_message
                raise CartesioError(
                    f"command '{command.method}' is too large ({len(data)} bytes)"
                    if too_big
                    else "the controller's command queue is full: retry later",
                    task=command.task,
                )
        return future

    @property
    def latest(self) -> Snapshot | None:
        """The newest tick's snapshot (decoded from its row on first use, then kept)."""
        return self._decode_newest()

    def subscribe(
        self, maxsize: int = 10_000, wants: Callable[[int], bool] | None = None
    ) -> queue.Queue[Snapshot]:
        """A queue that receives the snapshot of every tick, or of the ticks ``wants(tick)``
        is true for (called on the reader thread: keep it cheap); dropping when full."""
        q: queue.Queue[Snapshot] = queue.Queue(maxsize)
        with self._lock:  # copied, never changed in place: the reader iterates its own
            self._subscribers = [*self._subscribers, (q, wants)]
        return q

    def unsubscribe(self, q: queue.Queue[Snapshot]) -> None:
        """Stop delivering to ``q``."""
        with self._lock:
            self._subscribers = [s for s in self._subscribers if s[0] is not q]

    def add_solution_sink(self, sink: SolutionSink) -> None:
        """Call ``sink(tick, q, v)`` on the reader thread for every tick, as soon as its row
        arrives (before any snapshot is decoded); after a stall of the reader, for the newest
        :data:`SOLUTION_CATCH_UP` ticks of the backlog only. A sink that raises is counted
        (:attr:`callback_errors`), never stops the reader."""
        with self._lock:
            self._solution_sinks = [*self._solution_sinks, sink]

    def remove_solution_sink(self, sink: SolutionSink) -> None:
        """Stop calling ``sink``."""
        with self._lock:
            self._solution_sinks = [s for s in self._solution_sinks if s != sink]

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        """Block until a snapshot of tick >= ``tick`` arrives; None on timeout or loop end."""
        deadline = time.monotonic() + timeout
        with self._published:
            while self._row_tick < tick:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.error is not None:
                    return None
                self._published.wait(remaining)
        return self.latest

    def close(self) -> None:
        """Leave: stop the reader, close the socket (the loop drops this client)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(2.0)
        self._sock.close()
        self._fail_pending("the client closed")

    def __enter__(self) -> CoreClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ reader thread
    def _follow(self) -> None:
        try:
            while not self._stop.is_set():
                self._wait_for_tick_signal()
                records = list(self._reader.poll(self.ring.slots))
                rows_left = sum(record.row is not None for record in records)
                for record in records:
                    if record.index != self._last_index + 1:
                        self.timing.gap()  # a lost record: no period across it
                    self._last_index = record.index
                    if record.row is not None:
                        rows_left -= 1
                        self._on_row(record.row, to_sinks=rows_left < SOLUTION_CATCH_UP)
                    elif record.data is not None:
                        self._on_event(record.data)
        except BaseException as exc:  # the loop's end (or a bug here): every waiter hears it
            self.error = exc
        finally:
            with self._published:
                self._published.notify_all()
            self._fail_pending(f"the control loop stopped: {self.error}")

    def _wait_for_tick_signal(self) -> None:
        """Sleep until the loop says it published (one byte per tick on the socket), at most
        :data:`LIVENESS_CHECK` s; raise when the socket says the control process is gone."""
        try:
            data = self._sock.recv(4096)
        except TimeoutError:
            return
        except OSError as exc:
            raise ConnectionError(f"control process '{self.name}' is gone ({exc})") from None
        if not data:
            raise ConnectionError(f"control process '{self.name}' (pid {self.pid}) ended")

    def _on_row(self, row: np.ndarray, to_sinks: bool) -> None:
        row.setflags(write=False)  # shared by the sinks and the snapshot
        tick, q, v = self._decoder.solution(row)
        if to_sinks:
            for solution_sink in self._solution_sinks:
                self._guarded(solution_sink, tick, q, v)
        started, compute = self._decoder.timing(row)
        self.timing.record(started, compute, 0.0)
        self.timing.overruns = self.status("overruns")
        newest = self._newest = [row, self._decoder.layout, None]
        with self._published:
            self._row_tick = tick
            self._published.notify_all()
        snapshot: Snapshot | None = None
        for subscriber, wants in self._subscribers:
            if wants is not None and not self._guarded(wants, tick):
                continue
            snapshot = snapshot or self._snapshot_of(newest)
            with contextlib.suppress(queue.Full):  # a slow subscriber loses, never stalls
                subscriber.put_nowait(snapshot)

    def _guarded(self, callback: Callable[..., Any], *args: Any) -> Any:
        """``callback(*args)``; False, counted, if it raises (a bug of its own, not the loop's
        end: the reader goes on)."""
        try:
            return callback(*args)
        except Exception as exc:
            self.callback_errors += 1
            self.last_callback_error = f"{type(exc).__name__}: {exc}"
            return False

    def _decode_newest(self) -> Snapshot | None:
        newest = self._newest  # one list per row: a newer row never mixes in
        return None if newest[0] is None else self._snapshot_of(newest)

    def _snapshot_of(self, newest: list[Any]) -> Snapshot:
        """``[row, layout, snapshot]``'s snapshot, decoded on first use (by two threads at
        worst, to the same result)."""
        if newest[2] is None:
            newest[2] = self._decoder.decode(newest[0], newest[1])
        snapshot: Snapshot = newest[2]
        return snapshot

    def _on_event(self, data: bytes) -> None:
        message = json.loads(data)
        kind = message.get("t")
        if kind == "reply":
            if message.get("client") != self.id:
                return
            with self._lock:
                future = self._pending.pop(message.get("id"), None)
            if future is None or not future.set_running_or_notify_cancel():
                return
            if message.get("ok"):
                future.set_result(message.get("value"))
            else:
                future.set_exception(CartesioError(str(message.get("error"))))
        elif kind == "string":
            self._strings[int(message["code"])] = str(message["text"])
        elif kind == "layout":
            self._decoder.layout = Layout.from_dict(message["layout"])
        elif kind == "fault":
            self.loop.last_fault = str(message.get("text", ""))
        elif kind == "bye":
            raise ConnectionError(f"control process '{self.name}' stopped")

    def _fail_pending(self, why: str) -> None:
        with self._lock:
            pending, self._pending = self._pending, {}
        for future in pending.values():
            if future.set_running_or_notify_cancel():
                future.set_exception(CartesioError(why))
