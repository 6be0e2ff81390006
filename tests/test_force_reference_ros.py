"""An Interaction task's force reference over ROS 2: the server in another process (the
acceleration controller on a Panda), this process the client, loopback DDS."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import panda_impedance_stack
from ros_harness import (  # first: it skips this module where ROS 2 is missing
    Topic,
    connected,
    matched,
    server_process,
    use_ros_env,
    wait_for,
    wait_for_rejections,
)

# isort: split
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import String

from cartesio_cli.errors import CartesioError
from cartesio_cli.ros import RosClient

DOMAIN_ID = 101 + os.getpid() % 100
STIFFNESS = 400.0  # N/m
STACK = panda_impedance_stack(STIFFNESS)


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosClient]:
    folder: Path = tmp_path_factory.mktemp("ros_force")
    use_ros_env(folder, DOMAIN_ID)
    process: subprocess.Popen[str]
    with server_process(folder, DOMAIN_ID, STACK) as (process, _lines):
        with connected(DOMAIN_ID) as c:
            yield c
        assert process.poll() is None  # every input below left it running


def _wrench(values: list[float], frame: str = "") -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = values[:3]
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = values[3:]
    return msg


def _settled(hand: Any) -> np.ndarray:
    """The hand's position once it has stopped moving (under 10 µm in 0.1 s)."""
    before = hand.get_current_pose().translation.copy()
    for _ in range(100):
        time.sleep(0.1)
        now = hand.get_current_pose().translation.copy()
        if np.linalg.norm(now - before) < 1e-5:
            return now
        before = now
    raise AssertionError(f"the hand still moves: {now}")


def test_the_force_reference_topic_moves_the_hand_by_f_over_k(client: RosClient) -> None:
    hand = client.get_task("Hand")
    start = _settled(hand)
    topic = matched(
        client.ros.node.create_publisher(WrenchStamped, "/cartesian/Hand/force_reference", 10)
    )
    topic.publish(_wrench([8.0, 0.0, -4.0, 0.0, 0.0, 0.0]))
    expected = np.array([8.0, 0.0, -4.0]) / STIFFNESS
    moved = lambda: hand.get_current_pose().translation - start  # noqa: E731
    assert wait_for(lambda: np.linalg.norm(moved() - expected) < 1e-3, 15.0), moved()
    # read back from the state topic, as it is applied
    np.testing.assert_array_equal(hand.get_force_reference(), [8.0, 0.0, -4.0, 0.0, 0.0, 0.0])
    # the service path (the proxy's command) takes it back
    hand.set_force_reference([0.0] * 6)
    assert wait_for(lambda: np.linalg.norm(moved()) < 1e-3, 15.0), moved()
    np.testing.assert_array_equal(hand.get_force_reference(), np.zeros(6))
    assert np.linalg.norm(_settled(hand) - start) < 2e-4
    client.ros.node.destroy_publisher(topic)


def test_a_malformed_force_reference_is_refused_and_the_server_keeps_running(
    client: RosClient,
) -> None:
    hand = client.get_task("Hand")
    start = _settled(hand)
    errors = Topic(client, String, "/cartesian/errors")
    topic = matched(
        client.ros.node.create_publisher(WrenchStamped, "/cartesian/Hand/force_reference", 10)
    )
    for msg in (
        _wrench([0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]),
        _wrench([0.0, 0.0, -3e4, 0.0, 0.0, 0.0]),
        _wrench([0.0, 0.0, -5.0, 0.0, 0.0, 0.0], frame="panda_link3"),
    ):
        topic.publish(msg)
    wait_for_rejections(
        errors,
        ("wrench[1] must be a finite number", "wrench[2] must be", "not 'panda_link3'"),
    )
    with pytest.raises(CartesioError, match="Postural task has no 'set_force_reference'"):
        client.get_task("Postural").set_force_reference([0.0] * 6)
    with pytest.raises(CartesioError, match="a Postural task has no force reference"):
        client.get_task("Postural").get_force_reference()
    time.sleep(0.5)  # none of them got through: the hand stays where it was
    assert np.linalg.norm(hand.get_current_pose().translation - start) < 1e-3
    np.testing.assert_array_equal(hand.get_force_reference(), np.zeros(6))
    client.ros.node.destroy_publisher(topic)
    errors.close()
