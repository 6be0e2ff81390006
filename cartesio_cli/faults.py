"""Faults: what failed inside the control loop, counted instead of stopping it.

A library call that should never fail (Ruckig, the QP, a feedback module) sometimes does on
input nobody foresaw. The loop must not die of it: the part that failed is made safe (the
task holds, the module is switched off, the tick commands zero velocity), and the fault is
counted here, with its last message, for the heartbeat, the REPL and the logs.
"""

from __future__ import annotations

import threading
from collections import Counter

from cartesio_cli.validation import quote


class FaultLog:
    """Counts faults by where they happened; the last message of each. Thread-safe to read."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.by_place: Counter[str] = Counter()
        self.last: str = ""

    def record(self, place: str, exc: BaseException) -> str:
        """Count a fault at ``place`` (``task 'Hand'``, ``module 'stabilizer'``...); its text."""
        text = f"{place}: {type(exc).__name__}: {quote(str(exc), 200)}"
        with self._lock:
            self.by_place[place] += 1
            self.last = text
        return text

    @property
    def count(self) -> int:
        """Faults so far."""
        with self._lock:
            return sum(self.by_place.values())
