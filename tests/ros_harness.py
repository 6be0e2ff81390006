"""A ROS 2 controller server in a subprocess and helpers to talk to it (for the ROS tests).

``server_process`` starts ``python -m cartesio_cli.ros.server`` on a stack, with discovery kept
on this host, a domain id of the caller's and a temporary log folder; ``Topic``,
``call_service`` and ``wait_for`` are what the tests use to observe and drive it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pinocchio as pin
import pytest
import yaml
from conftest import PANDA_HAND_STACK

from cartesio_cli.ros.env import ros_available

_MISSING = ros_available()
if _MISSING is not None:  # every test module that imports this one is skipped
    pytest.skip(f"ROS 2 not available: {_MISSING}", allow_module_level=True)

from geometry_msgs.msg import PoseStamped  # noqa: E402

from cartesio_cli.ros import RosClient  # noqa: E402
from cartesio_cli.ros.client import RosTaskProxy  # noqa: E402
from cartesio_cli.ros.transport import wait_future  # noqa: E402

PANDA_STACK = {
    **PANDA_HAND_STACK,
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.1},
    "Postural": {"type": "Postural", "lambda": 0.02},
}
SERVER_LIFETIME = 240.0  # s; the fixtures stop it long before


def ros_env(log_dir: Path, domain_id: int) -> dict[str, str]:
    """The whole environment, with this run's network hygiene."""
    env = dict(os.environ)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=str(domain_id),
        ROS_LOG_DIR=str(log_dir),
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def use_ros_env(folder: Path, domain_id: int) -> None:
    """Give this process (the client) the same network hygiene."""
    for key, value in ros_env(folder / "log", domain_id).items():
        if key.startswith("ROS_"):
            os.environ[key] = value


@contextmanager
def server_process(
    folder: Path, domain_id: int, stack: dict[str, Any] = PANDA_STACK, *options: str
) -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """A running server (and the lines it printed); stopped by SIGINT, checked clean."""
    path = folder / "server_stack.yaml"
    path.write_text(yaml.safe_dump(stack))
    arguments = [str(path), "--rate", "1000", "--duration", str(SERVER_LIFETIME), *options]
    with ros_server(folder, domain_id, *arguments) as (process, lines):
        yield process, lines
    output = "".join(lines)
    assert process.returncode == 0, output
    assert "timing:" in output, output


@contextmanager
def ros_server(
    folder: Path, domain_id: int, *arguments: str
) -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """``python -m cartesio_cli.ros.server ARGUMENTS`` on ``domain_id``, until it says it
    serves (and the lines it printed); stopped by SIGINT at the end if it still runs."""
    command = [sys.executable, "-m", "cartesio_cli.ros.server", *arguments]
    process = subprocess.Popen(
        [*command, "--domain-id", str(domain_id)],
        env=ros_env(folder / "log", domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            lines.append(line)
            if "server ready" in line:
                ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        if not ready.wait(90):
            raise AssertionError("the ROS server did not start:\n" + "".join(lines))
        yield process, lines
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)  # a clean shutdown, like Ctrl-C
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(5)
        reader.join(5)


@contextmanager
def connected(domain_id: int) -> Iterator[RosClient]:
    """A client of the server on ``domain_id``."""
    with RosClient(domain_id=domain_id, timeout=10.0, connect_timeout=30.0) as client:
        yield client


class Topic:
    """Collects the messages of a topic on the client's node."""

    def __init__(self, client: RosClient, msg_type: Any, name: str, qos: Any = 100) -> None:
        self.messages: list[tuple[float, Any]] = []
        self._lock = threading.Lock()
        node = client.ros.node
        self.sub = node.create_subscription(msg_type, name, self._on, qos)
        self._node = node

    def _on(self, msg: Any) -> None:
        with self._lock:
            self.messages.append((time.monotonic(), msg))

    def wait(self, count: int = 1, timeout: float = 10.0) -> list[Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.messages) >= count:
                    return [m for _, m in self.messages]
            time.sleep(0.01)
        raise AssertionError(f"only {len(self.messages)} of {count} messages")

    def clear(self) -> None:
        with self._lock:
            self.messages.clear()

    def close(self) -> None:
        self._node.destroy_subscription(self.sub)


def wait_for_rejections(errors: Topic, expected: Any, timeout: float = 10.0) -> None:
    """Until every text of ``expected`` was said on the errors topic ``errors`` — by text,
    not by count: an earlier test's rejection may still be on its way there."""
    said = lambda: " | ".join(m.data for _, m in list(errors.messages))  # noqa: E731
    assert wait_for(lambda: all(e in said() for e in expected), timeout), said()


def call_service(
    client: RosClient, srv_type: Any, name: str, request: Any, timeout: float = 10.0
) -> Any:
    service = client.ros.node.create_client(srv_type, name)
    try:
        assert service.wait_for_service(timeout_sec=10.0), name
        future = service.call_async(request)
        assert wait_future(future, timeout), name
        return future.result()
    finally:
        client.ros.node.destroy_client(service)


def matched(publisher: Any, timeout: float = 10.0) -> Any:
    """``publisher`` once discovery matched a subscription (a message published before that
    is lost: DDS does not keep it for late joiners)."""
    assert wait_for(lambda: publisher.get_subscription_count() > 0, timeout), "no subscriber"
    return publisher


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def home(client: RosClient) -> RosTaskProxy:
    """The Hand task back in position mode, active, in the world, at rest."""
    hand = client.get_task("Hand")
    if hand.get_base_link() != "world":
        hand.set_base_link("world")
    if not hand.get_active():
        hand.set_active(True)
    hand.set_control_mode("position")
    hand.set_lambda(0.1)
    assert hand.wait_reach(10.0)
    return hand


def pose_stamped(pose: pin.SE3) -> PoseStamped:
    q = pin.Quaternion(pose.rotation)
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = pose.translation.tolist()
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q.x, q.y, q.z, q.w
    return msg
