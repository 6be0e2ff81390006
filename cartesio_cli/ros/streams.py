"""Streaming references (topics): at most one queued command per stream, latest wins.

A client may publish references far faster than the loop runs (a 5 kHz teleoperation stream
against a 1 kHz loop). Only the newest reference matters, so each stream keeps one command in
the loop's queue; messages that arrive meanwhile replace the waiting one (postures merge, so
partial JointStates naming different joints all count). Pose and twist streams take the
messages serialised and decode only the one that is sent, so a flood costs little more than
its callbacks. Rejections are reported, never raised into the ROS callback.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from cartesio_cli.ros.bridge import LoopBridge
from cartesio_cli.ros.guard import describe
from cartesio_cli.runtime.commands import Command

Merge = Callable[[Command, Command], Command]
# A command, or a function making it: built only if it is sent (most of a flood is not).
Offer = Command | Callable[[], Command]


def replace(_old: Command, new: Command) -> Command:
    """The newer command wins."""
    return new


def merge_posture(old: Command, new: Command) -> Command:
    """Both postures, the newer value for joints named twice."""
    posture = {**old.args.get("posture", {}), **new.args.get("posture", {})}
    return Command(new.method, new.task, {"posture": posture}, new.source)


class LatestWins:
    """One stream of reference commands for one task."""

    def __init__(self, bridge: LoopBridge, merge: Merge = replace) -> None:
        self.bridge = bridge
        self.merge = merge
        self.received = 0
        self._lock = threading.Lock()
        self._busy = False
        self._waiting: Offer | None = None

    def offer(self, command: Offer) -> None:
        """Send ``command`` now, or make it the next one when the previous was applied."""
        with self._lock:
            self.received += 1
            if self._busy:
                waiting = self._waiting
                if isinstance(waiting, Command) and isinstance(command, Command):
                    command = self.merge(waiting, command)
                self._waiting = command
                return
            self._busy = True
        self._send(command)

    def _send(self, offer: Offer) -> None:
        try:
            command = offer if isinstance(offer, Command) else offer()
            future = self.bridge.submit(command)
        except Exception as exc:  # a bad message: reported, and the stream stays usable
            self.bridge.report(describe(exc))
            self._next()
            return
        future.add_done_callback(self._done)

    def _done(self, future: Future[Any]) -> None:  # runs in the control thread: no ROS here
        try:
            error = future.exception()
            if error is not None:
                self.bridge.report(describe(error))
        finally:
            self._next()

    def _next(self) -> None:
        with self._lock:
            command, self._waiting = self._waiting, None
            if command is None:
                self._busy = False
                return
        self._send(command)
