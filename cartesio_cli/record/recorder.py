"""The recorder: control-side producer of a bag written by a separate writer process.

On the control side a tick costs one row copy into shared memory (see
:mod:`~cartesio_cli.record.layout` and :mod:`~cartesio_cli.record.ring`): no
serialization, no I/O, no lock held across anything slow. Serialization and writing run in
a child process (:mod:`~cartesio_cli.record.writer`), so they do not compete with the
control loop for the GIL. A real-time recorder drops (and counts) rather than wait when the
ring is full; an offline one waits.

In a control process the loop has already written the tick's row for its clients
(:class:`PublishedRows`): the recorder then shares its string codes and copies that row
instead of encoding it a second time, adding only the simulation block.

If this process dies (even ``kill -9``), the writer sees its stdin close and finishes the
bag with everything committed to the ring.
"""

from __future__ import annotations

import atexit
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from cartesio_cli.backends.base import simulation_of
from cartesio_cli.errors import CartesioError
from cartesio_cli.record.layout import (
    Layout,
    RowEncoder,
    StringTable,
    layout_for,
    same_up_to_sim,
)
from cartesio_cli.record.ring import Ring
from cartesio_cli.robot.description import viewer_urdf
from cartesio_cli.runtime.commands import QUERIES, Command
from cartesio_cli.runtime.snapshot import Snapshot, take_snapshot

STORAGES = ("mcap", "sqlite3")


@runtime_checkable
class PublishedRows(Protocol):
    """A runner that writes every tick's row itself (the control process's
    :class:`~cartesio_cli.control_process.core.ControlCore`)."""

    strings: StringTable  # the codes of its rows' strings
    layout: Layout  # of its rows (no simulation block)
    row: np.ndarray  # the row of tick :attr:`row_tick` (a reused buffer: read it in the sink)
    row_tick: int


@dataclass(frozen=True)
class RecorderStats:
    """What a finished recording holds."""

    path: Path
    rows: int
    messages: int
    events: int
    dropped: int
    ring_records: int


class Recorder:
    """Writes the snapshots, commands and transitions of one run to a rosbag2 folder.

    Build it with :func:`attach_recorder`. ``realtime`` drops records when the writer falls
    behind (never blocking the loop); otherwise the control side waits for room.
    ``flush_interval`` (s) bounds what a crash of the writer process itself can lose;
    ``tf_rate`` (Hz) is the rate of ``/tf``; ``every`` records one tick in that many;
    ``nice`` is the writer process's niceness (10 for real-time recordings: the loop first).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: dict[str, Any],
        *,
        storage: str = "mcap",
        compression: bool = True,
        realtime: bool = False,
        slots: int = 4096,
        flush_interval: float = 0.25,
        tf_rate: float = 100.0,
        every: int = 1,
        nice: int | None = None,
    ) -> None:
        if storage not in STORAGES:
            raise CartesioError(f"unknown bag storage '{storage}' (use mcap or sqlite3)")
        self.path = Path(path)
        if self.path.exists():
            raise CartesioError("the recording already exists: choose another path", file=path)
        self.metadata = metadata
        self.storage = storage
        self.compression = compression
        self.realtime = realtime
        self.slots = slots
        self.flush_interval = flush_interval
        self.tf_rate = tf_rate
        self.every = max(1, int(every))
        self.nice = (10 if realtime else 0) if nice is None else nice
        self.stats: RecorderStats | None = None
        self.loop: Any = None
        self._ring: Ring | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._encoder: RowEncoder | None = None
        self._strings = StringTable(self._new_string)
        self._row = np.zeros(0)
        self._alive = threading.Event()
        self._frames: tuple[str, ...] = ()
        self._sim: Any = None
        self._layout_version = 0
        self._encoded_controller: Any = None  # the controller record_tick's layout is for
        self._published: PublishedRows | None = None  # rows the loop writes anyway
        self._prefix: tuple[Any, Any, bool] = (None, None, False)  # layouts compared, answer
        self._previous_sigterm: Any = None

    # ------------------------------------------------------------------ lifecycle
    def start(
        self,
        loop: Any,
        frames: tuple[str, ...] = (),
        sim: Any = None,
        record_first: bool = True,
        published: PublishedRows | None = None,
    ) -> None:
        """Spawn the writer for ``loop`` (not running in another thread yet).

        ``record_first`` records the loop's current state at once (offline runs; a runner
        publishes its own first snapshot when it starts). ``published``: the runner's own
        rows, copied instead of encoded again while their layout is this recording's.
        """
        if self._proc is not None:
            raise CartesioError("the recorder is already started")
        self.loop = loop
        self._frames = frames
        self._sim = sim
        if published is not None:
            self._strings = published.strings  # the same codes: its rows can be copied
        loop.robot.update(loop.q)
        first = take_snapshot(loop, 0.0, frames)
        layout = layout_for(loop, first, sim)
        width = max(layout.width * 2, 64) + 2
        self._ring = Ring.create(self.slots, width)
        self._use_layout(layout)
        self._encoded_controller = loop.controller
        tf_every = max(1, int(round(1.0 / (loop.dt * self.tf_rate)))) if self.tf_rate > 0 else 0
        config = {
            "path": str(self.path.resolve()),
            "ring_fd": self._ring.fd,
            "storage": self.storage,
            "compression": self.compression,
            "flush_interval": self.flush_interval,
            "tf_every": tf_every or 10**9,
            "nice": self.nice,
            "layout": layout.to_dict(),
            "metadata": {**self.metadata, "recorder": self._settings()},
            # The writer computes /tf from each row's q with the very same model.
            "model": loop.robot.model.saveToString(),
            "description": viewer_urdf(loop.robot.config.urdf, local_meshes=False),
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        os.set_inheritable(self._ring.fd, True)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "cartesio_cli.record.writer"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,  # Ctrl-C reaches us, not the writer: we close it
            pass_fds=(self._ring.fd,),
        )
        os.set_inheritable(self._ring.fd, False)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write((json.dumps(config) + "\n").encode())
        self._proc.stdin.flush()
        answer = self._proc.stdout.readline().decode().strip()
        if answer != "ready":
            self._proc.wait(5)
            raise CartesioError(f"the bag writer did not start (got {answer!r})", file=self.path)
        self._alive.set()
        if published is not None:
            published.strings.listen(self._new_string)  # the codes so far, then the new ones
            self._published = published
        atexit.register(self.close)
        self._install_sigterm()
        if record_first:
            self.record_snapshot(first)

    def _settings(self) -> dict[str, Any]:
        return {
            "storage": self.storage,
            "realtime": self.realtime,
            "flush_interval": self.flush_interval,
            "tf_rate": self.tf_rate,
            "every": self.every,
            "frames": list(self._frames),
        }

    def close(self, timeout: float = 30.0) -> RecorderStats | None:
        """Finish the bag (safe to call twice); the stats of the recording."""
        if self._proc is None:
            return self.stats
        proc, self._proc = self._proc, None
        self._alive.clear()
        self._restore_sigterm()
        atexit.unregister(self.close)
        try:
            out, _ = proc.communicate(input=b"close\n", timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        lines = out.decode().strip().splitlines()
        if proc.returncode != 0 or not lines:
            print(
                f"warning: the bag writer of {self.path} died (exit {proc.returncode}); "
                f"`cartesio recover {self.path}` keeps what it had flushed",
                file=sys.stderr,
            )
            return None
        data = json.loads(lines[-1])
        self.stats = RecorderStats(
            path=self.path,
            rows=int(data["rows"]),
            messages=int(data["messages"]),
            events=int(data["events"]),
            dropped=int(data["dropped"]),
            ring_records=int(data["ring_records"]),
        )
        return self.stats

    @property
    def recording(self) -> bool:
        """Whether the writer is running."""
        return self._proc is not None and self._proc.poll() is None

    @property
    def dropped(self) -> int:
        """Records dropped so far (ring full)."""
        if self.stats is not None:
            return self.stats.dropped
        return self._ring.dropped if self._ring is not None else 0

    # ------------------------------------------------------------------ signals
    def _install_sigterm(self) -> None:
        """Turn SIGTERM into SystemExit so ``finally`` blocks (and :meth:`close`) run."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return

        def terminate(signum: int, _frame: Any) -> None:
            raise SystemExit(128 + signum)

        self._previous_sigterm = signal.signal(signal.SIGTERM, terminate)

    def _restore_sigterm(self) -> None:
        if self._previous_sigterm is None:
            return
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._previous_sigterm)
        self._previous_sigterm = None

    # ------------------------------------------------------------------ producing
    def _block(self) -> bool:
        return not self.realtime

    def _event(self, event: dict[str, Any]) -> None:
        ring = self._ring
        if ring is None or not self._alive.is_set():
            return
        payload = json.dumps(event, separators=(",", ":")).encode()
        ring.put_event(payload, block=self._block(), alive=self._alive)

    def _new_string(self, code: int, text: str) -> None:
        self._event({"type": "strings", "codes": {str(code): text}})

    def _use_layout(self, layout: Layout) -> None:
        assert self._ring is not None
        if layout.width > self._ring.payload_floats:
            raise CartesioError(
                f"a tick needs {layout.width} floats, more than the recorder's slots hold"
            )
        self._encoder = RowEncoder(layout, self._strings, self._sim)
        self._row = np.zeros(layout.width)

    def record_snapshot(self, snapshot: Snapshot, wall: float | None = None) -> None:
        """Record one tick's snapshot (on the control side: cheap, non-blocking if real-time)."""
        encoder, ring = self._encoder, self._ring
        if encoder is None or ring is None or not self._alive.is_set():
            return
        if snapshot.tick % self.every:
            return
        if not encoder.matches(snapshot):
            self._layout_version += 1
            layout = layout_for(self.loop, snapshot, self._sim, self._layout_version)
            self._use_layout(layout)
            self._event({"type": "layout", "layout": layout.to_dict()})
            encoder = self._encoder
            assert encoder is not None
        row = self._row
        if wall is None:  # the tick's start: periods then match the runner's own timing
            wall = time.perf_counter() if snapshot.started is None else snapshot.started
        encoder.encode(snapshot, wall, row)
        ring.put_row(row, block=self._block(), alive=self._alive)

    def record_tick(self, loop: Any, started: float) -> None:
        """Record the tick ``loop`` has just made, which began at ``started`` (a runner's sink,
        on the loop thread): its row is written straight from the loop's state, no snapshot
        built, except to check the layout once after a controller swap."""
        if loop.ticks % self.every:
            return
        if loop.controller is not self._encoded_controller:
            self._encoded_controller = loop.controller
            self.record_snapshot(take_snapshot(loop, loop.last_compute_time, self._frames, started))
            return
        encoder, ring = self._encoder, self._ring
        if encoder is None or ring is None or not self._alive.is_set():
            return
        published = self._published
        if published is not None and published.row_tick == loop.ticks and self._copies(published):
            width = published.layout.width
            self._row[:width] = published.row[:width]
            if self._sim is not None:
                encoder.encode_sim(self._row)
        else:
            encoder.encode_live(loop, started, self._row)
        ring.put_row(self._row, block=self._block(), alive=self._alive)

    def _copies(self, published: PublishedRows) -> bool:
        """Whether the published rows are this recording's up to the simulation block
        (compared again only when either layout changes)."""
        assert self._encoder is not None
        ours, theirs = self._encoder.layout, published.layout
        if self._prefix[0] is not ours or self._prefix[1] is not theirs:
            self._prefix = (ours, theirs, same_up_to_sim(ours, theirs))
        return self._prefix[2]

    def observe(self, loop: Any) -> None:
        """Session observer (offline runs): snapshot the loop after its tick and record it."""
        if loop.ticks % self.every:
            return
        self.record_snapshot(take_snapshot(loop, loop.last_compute_time, self._frames))

    def on_command(self, time_: float, command: Command, error: str | None) -> None:
        """Command listener of the loop (called on the control thread when applied)."""
        if command.task is None and command.method == "record_transition":
            return  # recorded as the transition it announces (record_transition)
        if command.task is None and command.method in QUERIES:
            return  # changes nothing: a replay need not ask again
        tick = int(self.loop.ticks) if self.loop is not None else 0
        self._event(
            {
                "type": "command",
                "time": time_,
                "tick": tick,
                "source": command.source,
                "task": command.task or "",
                "method": command.method,
                "json": command.to_json(),
                "error": error or "",
            }
        )

    def record_transition(
        self, time: float, machine: str, source: str, target: str, event: str
    ) -> None:
        """A behaviour state machine went from ``source`` to ``target`` on ``event``."""
        self._event(
            {
                "type": "transition",
                "time": float(time),
                "machine": machine,
                "source": source,
                "target": target,
                "event": event,
            }
        )


def default_bag_path(stack: str | Path | None, folder: str | Path = "bags") -> Path:
    """``bags/<stack name>-<YYYYmmdd-HHMMSS>`` (a new folder name for a run's bag)."""
    stem = Path(stack).stem if stack is not None else "run"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(folder) / f"{stem}-{stamp}"
    k = 1
    while path.exists():
        k += 1
        path = Path(folder) / f"{stem}-{stamp}-{k}"
    return path


def attach_recorder(
    session: Any,
    path: str | Path,
    *,
    runner: Any = None,
    stack_text: str | None = None,
    **options: Any,
) -> Recorder:
    """Record a :class:`~cartesio_cli.session.Session` run to the rosbag2 folder ``path``
    (the session part :class:`BagRecording`, attached).

    Offline (``runner`` None): the recorder becomes a session observer and the bag is closed
    when the session closes (end of :meth:`Session.run`). With a
    :class:`~cartesio_cli.runtime.runner.RealtimeRunner` or a control process's
    :class:`~cartesio_cli.control_process.core.ControlCore` (not started yet) it records
    every published tick on the loop thread, dropping rather than blocking; the bag closes with
    the session (or call :meth:`Recorder.close` after :meth:`RealtimeRunner.stop`). Commands
    are recorded in both cases. ``options`` go to :class:`Recorder` (``storage``,
    ``flush_interval``, ...).
    """
    part = session.attach(BagRecording(path, runner=runner, stack_text=stack_text, **options))
    assert part.recorder is not None
    return part.recorder


class BagRecording:
    """A session part (:mod:`cartesio_cli.parts`): the run recorded to the rosbag2 folder
    ``path`` (``runner``: a real-time runner, not started yet; see :func:`attach_recorder`)."""

    def __init__(
        self,
        path: str | Path,
        *,
        runner: Any = None,
        stack_text: str | None = None,
        **options: Any,
    ) -> None:
        self.path, self.runner, self.stack_text, self.options = path, runner, stack_text, options
        self.recorder: Recorder | None = None

    def attach(self, session: Any) -> None:
        from cartesio_cli.record.metadata import collect_metadata

        runner, loop = self.runner, session.loop
        if runner is not None and runner.running:
            raise CartesioError("attach the recorder before starting the runner")
        options = {"realtime": runner is not None, **self.options}
        recorder = Recorder(self.path, collect_metadata(session, self.stack_text), **options)
        frames: tuple[str, ...] = runner.frames if runner is not None else ()
        published = runner if isinstance(runner, PublishedRows) else None
        recorder.start(
            loop,
            frames,
            simulation_of(session.backend),
            record_first=runner is None,
            published=published,
        )
        loop.command_listeners.append(recorder.on_command)
        loop.transition_listeners.append(recorder.record_transition)
        if runner is not None:
            runner.add_sink(recorder.record_tick)  # on the loop thread: a shared-memory copy
        else:
            session.observers.append(recorder.observe)
        self.recorder = recorder

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()

    def summary(self) -> str | None:
        return f"recording: {self.path}  (cartesio info {self.path})"
