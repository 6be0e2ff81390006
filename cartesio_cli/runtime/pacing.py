"""Pace a loop to wall-clock time (``--realtime``): sleep until each period's deadline."""

from __future__ import annotations

import time


class WallClockPacer:
    """Sleeps so that tick ``k`` ends no earlier than ``start + k * period`` (no drift)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.start = time.perf_counter()
        self.ticks = 0
        self.late = 0

    def wait(self) -> None:
        """Block until the end of the current period; count ticks that were already late."""
        self.ticks += 1
        deadline = self.start + self.ticks * self.period
        remaining = deadline - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)
        else:
            self.late += 1
