"""Timed velocity jogs that run in the background while the prompt stays usable."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from cartesio_cli.client.streaming import velocity_sender
from cartesio_cli.errors import CartesioError

# Resend period of a jog's twist: well inside the controller's velocity time-to-live.
RESEND_PERIOD = 0.04


class Jog:
    """Sends one twist to a task for ``duration`` seconds from a daemon thread.

    The task is switched to velocity mode for the jog and back to its previous mode once it
    has come to rest. :meth:`cancel` stops resending: the controller's velocity time-to-live
    then brakes the task.
    """

    def __init__(self, proxy: Any, twist: Sequence[float] | np.ndarray, duration: float) -> None:
        self.proxy = proxy
        self.twist = [float(v) for v in twist]
        self.duration = float(duration)
        self.error: str | None = None
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"jog-{proxy.name}", daemon=True)

    def start(self) -> Jog:
        """Switch the mode and start sending (errors in the switch raise here)."""
        self._previous = self.proxy.get_control_mode()
        if self._previous != "velocity":
            self.proxy.set_control_mode("velocity")
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Stop resending the twist."""
        self._cancel.set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the jog to end (the task at rest, its mode restored)."""
        self._thread.join(timeout)

    @property
    def running(self) -> bool:
        """Whether the jog is still under way."""
        return self._thread.is_alive()

    def _run(self) -> None:
        end = time.monotonic() + self.duration
        send = velocity_sender(self.proxy)
        try:
            while not self._cancel.is_set() and time.monotonic() < end:
                send(self.twist)
                self._cancel.wait(min(RESEND_PERIOD, max(0.0, end - time.monotonic())))
            self.proxy.wait_reach(2.0)
            if self._previous != "velocity" and self.proxy.get_control_mode() == "velocity":
                self.proxy.set_control_mode(self._previous)
        except CartesioError as exc:
            self.error = exc.format()
            print(f"\n{self.proxy.name}: jog stopped: {self.error}", file=sys.stderr, flush=True)


def twist_of(
    vx: float, vy: float, vz: float, wx: float, wy: float, wz: float, task: str
) -> np.ndarray:
    """The 6-D twist ``[v, ω]`` of a jog, checked finite."""
    twist = np.array([vx, vy, vz, wx, wy, wz], dtype=float)
    if not np.all(np.isfinite(twist)):
        raise CartesioError(f"jog velocities must be finite, got {twist.tolist()}", task=task)
    return twist
