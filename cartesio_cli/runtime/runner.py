"""The real-time runtime: the control loop in its own thread at a fixed rate.

The loop thread never blocks on I/O: commands reach it through the loop's bounded
:class:`~cartesio_cli.runtime.commands.CommandQueue` (drained at the start of each tick),
and after each tick it publishes an immutable :class:`Snapshot` — the latest one is always
readable as :attr:`RealtimeRunner.latest`, and subscribers get every one through bounded
queues (a full queue drops, and counts, rather than stalling the loop).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np

from cartesio_cli.interface.planning import InlinePlanner, ThreadPlanner
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.loop import ControlLoop
from cartesio_cli.runtime.snapshot import Snapshot, take_snapshot


@dataclass(frozen=True)
class TimingSummary:
    """Loop timing over the recent window (seconds)."""

    ticks: int
    period_mean: float
    period_max: float
    jitter_rms: float
    jitter_p99: float
    compute_p50: float
    compute_p99: float
    compute_max: float
    overruns: int
    # The whole tick: compute, a simulator's step, the snapshot and its publication.
    tick_p50: float = 0.0
    tick_p99: float = 0.0


class TimingStats:
    """Period (start to start) and compute time of the last ``window`` ticks.

    The compute time is the controller's (commands, read, feedback modules, IK, write), as
    in CartesI/O's timing figure; a tick overruns when the whole of it (with a simulator's
    step) takes longer than the period.

    Ring buffers written by the loop thread; :meth:`summary` copies them, so readers in other
    threads never iterate a container that is being appended to.
    """

    def __init__(self, period: float, window: int = 10_000) -> None:
        self.period = period
        self.window = window
        self._periods = np.full(window, np.nan)
        self._computes = np.full(window, np.nan)
        self._busy = np.full(window, np.nan)
        self.overruns = 0
        self.ticks = 0
        self._last_start: float | None = None

    def record(self, start: float, compute: float, busy: float | None = None) -> None:
        """Account one tick that started at ``start``, computed for ``compute`` s and took
        ``busy`` s in all (default: ``compute``)."""
        i = self.ticks % self.window
        self._periods[i] = np.nan if self._last_start is None else start - self._last_start
        self._computes[i] = compute
        whole = compute if busy is None else busy
        self._busy[i] = whole
        self._last_start = start
        self.ticks += 1
        if whole > self.period:
            self.overruns += 1

    def gap(self) -> None:
        """Ticks were missed (a reader lost some): the next tick starts no period."""
        self._last_start = None

    def _ordered(self, ring: np.ndarray) -> np.ndarray:
        start = self.ticks % self.window if self.ticks >= self.window else 0
        values = np.roll(ring.copy(), -start)
        return values[np.isfinite(values)]

    @property
    def periods(self) -> np.ndarray:
        """Recorded periods (s), oldest first (a copy)."""
        return self._ordered(self._periods)

    @property
    def computes(self) -> np.ndarray:
        """Recorded compute times (s), oldest first (a copy)."""
        return self._ordered(self._computes)

    @property
    def busy(self) -> np.ndarray:
        """Recorded whole-tick times (s), oldest first (a copy)."""
        return self._ordered(self._busy)

    def describe(self) -> str:
        """One line: period and jitter, overruns, compute percentiles (ms)."""
        t = self.summary()
        sampled = min(t.ticks, self.window)
        window = "" if sampled == t.ticks else f" (periods and compute: the last {sampled} ticks)"
        return (
            f"period {t.period_mean * 1e3:.3f} ms (nominal {self.period * 1e3:.3f}), jitter RMS "
            f"{t.jitter_rms * 1e3:.3f} ms, p99 {t.jitter_p99 * 1e3:.3f} ms; {t.overruns} of "
            f"{t.ticks} ticks longer than the period; compute p50 {t.compute_p50 * 1e3:.3f} ms, "
            f"p99 {t.compute_p99 * 1e3:.3f} ms, max {t.compute_max * 1e3:.2f} ms{window}"
        )

    def summary(self) -> TimingSummary:
        """Jitter (RMS and p99 of |period − nominal|) and compute-time percentiles."""
        periods, computes, busy = self.periods, self.computes, self.busy
        if periods.size == 0:
            periods = np.full(1, self.period)
        if computes.size == 0:
            computes = np.zeros(1)
        if busy.size == 0:
            busy = np.zeros(1)
        deviation = np.abs(periods - self.period)
        return TimingSummary(
            ticks=self.ticks,
            period_mean=float(periods.mean()),
            period_max=float(periods.max()),
            jitter_rms=float(np.sqrt(np.mean(deviation**2))),
            jitter_p99=float(np.percentile(deviation, 99)),
            compute_p50=float(np.percentile(computes, 50)),
            compute_p99=float(np.percentile(computes, 99)),
            compute_max=float(computes.max()),
            overruns=self.overruns,
            tick_p50=float(np.percentile(busy, 50)),
            tick_p99=float(np.percentile(busy, 99)),
        )


class RealtimeRunner:
    """Runs a :class:`ControlLoop` in a thread, paced to wall-clock time.

    ``snapshot_every`` publishes one snapshot per that many ticks; ``frames`` are link
    poses to include in every snapshot (for TF); :attr:`timing` keeps the last
    ``timing_window`` ticks. If a tick raises, the thread stops and :attr:`error` holds it.
    """

    def __init__(
        self,
        loop: ControlLoop,
        snapshot_every: int = 1,
        frames: tuple[str, ...] = (),
        timing_window: int = 10_000,
    ) -> None:
        self.loop = loop
        self.snapshot_every = max(1, snapshot_every)
        self.frames = frames
        self.timing = TimingStats(loop.dt, timing_window)
        self.latest: Snapshot | None = None
        self.dropped = 0
        self.error: BaseException | None = None
        self._subscribers: list[queue.Queue[Snapshot]] = []
        self._sinks: list[Callable[[ControlLoop, float], None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._published = threading.Condition()
        self._planner: ThreadPlanner | None = None

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        """Start the loop thread (a first snapshot is available when this returns)."""
        if self._thread is not None:
            raise RuntimeError("the runner is already running")
        self.loop.robot.update(self.loop.q)
        self._publish(take_snapshot(self.loop, 0.0, self.frames))
        self.loop.controller.driver = None  # waits are in wall-clock time now
        self._planner = ThreadPlanner()
        self.loop.use_planner(self._planner)  # waypoints are planned off the loop thread
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="cartesio-control", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the loop thread and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        if self._planner is not None:
            self._planner.close()
            self.loop.use_planner(InlinePlanner())
            self._planner = None

    @property
    def running(self) -> bool:
        """Whether the loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def submit(self, command: Command) -> Future[Any]:
        """Queue a command for the next tick (see :class:`CommandQueue`)."""
        return self.loop.commands.submit(command)

    def subscribe(self, maxsize: int = 10_000) -> queue.Queue[Snapshot]:
        """A queue that receives every published snapshot (dropping when full)."""
        q: queue.Queue[Snapshot] = queue.Queue(maxsize)
        self._subscribers.append(q)
        return q

    def add_sink(self, sink: Callable[[ControlLoop, float], None]) -> None:
        """Call ``sink(loop, started)`` on the loop thread after each published tick that
        began at ``started`` (must not block)."""
        self._sinks.append(sink)

    def unsubscribe(self, q: queue.Queue[Snapshot]) -> None:
        """Stop delivering to ``q``."""
        if q in self._subscribers:
            self._subscribers.remove(q)

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        """Block until a snapshot of tick >= ``tick`` is published; None on timeout."""
        deadline = time.monotonic() + timeout
        with self._published:
            while self.latest is None or self.latest.tick < tick:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self.running or self.error is not None:
                    return None
                self._published.wait(remaining)
            return self.latest

    # ------------------------------------------------------------------ loop thread
    def _run(self) -> None:
        period = self.loop.dt
        deadline = time.perf_counter()
        try:
            while not self._stop.is_set():
                start = time.perf_counter()
                self.loop.tick()
                compute = self.loop.last_compute_time  # without the simulator's step
                if self.loop.ticks % self.snapshot_every == 0:
                    self._publish(take_snapshot(self.loop, compute, self.frames, start))
                # the whole tick (simulator step, snapshot and sinks too) counts for overruns
                self.timing.record(start, compute, time.perf_counter() - start)
                deadline += period
                remaining = deadline - time.perf_counter()
                if remaining > 0:
                    time.sleep(remaining)
                elif remaining < -period:
                    deadline = time.perf_counter()  # late by a whole period: do not burst
        except BaseException as exc:  # recorded for the caller; the thread ends cleanly
            self.error = exc
            with self._published:
                self._published.notify_all()  # waiters see the loop has stopped

    def _publish(self, snapshot: Snapshot) -> None:
        with self._published:
            self.latest = snapshot
            self._published.notify_all()
        for q in self._subscribers:
            try:
                q.put_nowait(snapshot)
            except queue.Full:
                self.dropped += 1
        started = snapshot.started if snapshot.started is not None else time.perf_counter()
        for sink in self._sinks:
            sink(self.loop, started)
