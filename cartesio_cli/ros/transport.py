"""The client :class:`~cartesio_cli.runtime.client.Transport` over ROS 2.

Calls go through the server's ``/cartesian/command`` service as the runtime's own
:class:`Command` data (JSON), so every method of the in-process API is available remotely with
the same validation and error messages; the answer names the tick after which the effect is
visible, and :meth:`RosTransport.call` returns only once a state that recent arrived.
State comes from ``/cartesian/state`` (a snapshot per message).
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

from cartesio_msgs.msg import Heartbeat, State
from cartesio_msgs.srv import Command as CommandSrv

from cartesio_cli.errors import CartesioError
from cartesio_cli.ros import names
from cartesio_cli.ros.conversions import snapshot_from_msg
from cartesio_cli.ros.node import RosNode
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.snapshot import Snapshot


def wait_future(future: Any, timeout: float) -> bool:
    """Wait for an rclpy future completed by the executor thread; True if it is done."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout) or future.done()


class RosTransport:
    """Commands and state of a cartesio server reached through ROS 2."""

    def __init__(self, ros: RosNode) -> None:
        self.ros = ros
        node = ros.node
        self._service = node.create_client(CommandSrv, names.COMMAND)
        self._published = threading.Condition()
        self._state: State | None = None
        self._snapshot: Snapshot | None = None
        self.heartbeat: Heartbeat | None = None
        node.create_subscription(State, names.STATE, self._on_state, 10)
        node.create_subscription(Heartbeat, names.HEARTBEAT, self._on_heartbeat, 10)
        self._publishers: dict[str, Any] = {}
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ subscriptions
    def _on_state(self, msg: State) -> None:
        with self._published:
            self._state = msg
            self._snapshot = None
            self._published.notify_all()

    def _on_heartbeat(self, msg: Heartbeat) -> None:
        self.heartbeat = msg

    # ------------------------------------------------------------------ Transport
    def wait_for_server(self, timeout: float) -> None:
        """Block until the command service and a first state are there (discovery)."""
        deadline = time.monotonic() + timeout
        while not self._service.service_is_ready() or self._state is None:
            if time.monotonic() > deadline:
                raise CartesioError(
                    f"no cartesio server answered within {timeout:g} s on ROS_DOMAIN_ID="
                    f"{_domain()} (is `cartesio run ... --ros` running with the same domain id?)"
                )
            with self._published:
                self._published.wait(0.05)

    def call(self, command: Command, timeout: float) -> Any:
        """Apply a command on the server; its result, or :class:`CartesioError`."""
        payload = {"method": command.method, "task": command.task, "args": command.args}
        request = CommandSrv.Request(json=json.dumps(payload))
        future = self._service.call_async(request)
        if not wait_future(future, timeout):
            self._service.remove_pending_request(future)
            raise CartesioError(
                f"no answer from the cartesio server within {timeout:g} s", task=command.task
            )
        response = future.result()
        if response is None:
            raise CartesioError("the cartesio server's command service failed", task=command.task)
        if not response.success:
            raise CartesioError(response.message)
        self.wait_for_tick(int(response.tick), timeout)
        return json.loads(response.result_json) if response.result_json else None

    def snapshot(self) -> Snapshot:
        """The latest state received."""
        with self._published:
            if self._state is None:
                raise CartesioError("no state received from the cartesio server yet")
            if self._snapshot is None:
                self._snapshot = snapshot_from_msg(self._state)
            return self._snapshot

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        """Block until a state of tick >= ``tick`` arrived (None on timeout)."""
        deadline = time.monotonic() + timeout
        with self._published:
            while self._state is None or self._state.tick < tick:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._published.wait(remaining)
        return self.snapshot()

    # ------------------------------------------------------------------ streaming
    def publisher(self, msg_type: Any, topic: str) -> Any:
        """A (cached) publisher for streaming references."""
        with self._lock:
            pub = self._publishers.get(topic)
            if pub is None:
                pub = self._publishers[topic] = self.ros.node.create_publisher(msg_type, topic, 10)
            return pub


def _domain() -> str:
    import os

    return os.environ.get("ROS_DOMAIN_ID", "0")
