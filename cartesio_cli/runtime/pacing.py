"""Pace a loop to wall-clock time (``--realtime``): sleep until each period's deadline."""

from __future__ import annotations

import time

from cartesio_cli.runtime.runner import TimingStats


class WallClockPacer:
    """Sleeps so that tick ``k`` ends no earlier than ``start + k * period`` (no drift).

    :attr:`timing` holds the period (tick start to tick start) and the compute time of the
    last ``window`` ticks, as :class:`~cartesio_cli.runtime.runner.RealtimeRunner` does.
    """

    def __init__(self, period: float, window: int = 100_000) -> None:
        self.period = period
        self.start = time.perf_counter()
        self.ticks = 0
        self.late = 0
        self.timing = TimingStats(period, window)
        self._tick_start: float | None = None

    def wait(self, compute: float = 0.0) -> None:
        """Block until the end of the current period; count ticks that were already late.

        ``compute`` is the controller's time in the tick that just ended (for :attr:`timing`).
        """
        now = time.perf_counter()
        if self._tick_start is not None:
            self.timing.record(self._tick_start, compute, now - self._tick_start)
        self.ticks += 1
        deadline = self.start + self.ticks * self.period
        remaining = deadline - now
        if remaining > 0:
            time.sleep(remaining)
        else:
            self.late += 1
        self._tick_start = time.perf_counter()
