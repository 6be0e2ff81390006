"""Obstacles over ROS 2: a Panda server in MuJoCo (its own process, the control loop in a third)
and this process as the client. A sphere sent as a visualization_msgs/MarkerArray on
/cartesian/obstacles stops the hand at the safety distance, the heartbeat says which rule acts,
/cartesian/collision_markers draws it, a DELETE marker lets the hand go on; malformed markers
are refused by name on /cartesian/errors and the server keeps serving."""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest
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
from cartesio_msgs.msg import Heartbeat
from std_msgs.msg import String
from test_obstacles import SAFETY, _stack
from visualization_msgs.msg import Marker, MarkerArray

from cartesio_cli.ros import RosClient

DOMAIN_ID = 1 + (os.getpid() + 37) % 100


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosClient]:
    folder = tmp_path_factory.mktemp("ros_obstacles")
    use_ros_env(folder, DOMAIN_ID)
    with (
        server_process(folder, DOMAIN_ID, _stack(), "--backend", "mujoco"),
        connected(DOMAIN_ID) as c,
    ):
        yield c


def _sphere(name: str, centre: np.ndarray, radius: float, **fields: object) -> Marker:
    marker = Marker(ns=name, id=0, type=Marker.SPHERE, action=Marker.ADD, **fields)
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = map(float, centre)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = 2 * radius
    return marker


@pytest.mark.slow
def test_a_sphere_sent_as_a_marker_stops_the_hand_until_it_is_deleted(
    client: RosClient,
) -> None:
    node = client.ros.node
    obstacles = matched(node.create_publisher(MarkerArray, "/cartesian/obstacles", 10))
    drawn = Topic(client, MarkerArray, "/cartesian/collision_markers")
    heartbeat = Topic(client, Heartbeat, "/cartesian/heartbeat")
    hand = client.get_task("Hand")
    start = hand.get_current_pose()
    target = pin.SE3(start.rotation, start.translation + [0.0, 0.0, -0.15])
    obstacles.publish(MarkerArray(markers=[_sphere("ball", target.translation, 0.06)]))
    assert wait_for(lambda: client.get_safety()["obstacles"], 5.0)
    hand.set_waypoints([(2.0, target)])
    short = lambda: np.linalg.norm(hand.get_current_pose().translation - target.translation)  # noqa: E731
    held = lambda: (client.get_safety()["pairs"] or [{"held": False}])[0]  # noqa: E731
    assert wait_for(lambda: held()["held"], 10.0)  # the ball is in the way
    assert hand.wait_reach(5.0)  # the trajectory ends; the hand stays at the ball
    closest = held()
    assert closest["b"] == "ball" and abs(closest["distance"] - SAFETY) < 1e-3, closest
    assert short() > 0.06
    assert wait_for(lambda: any("ball" in " ".join(m.safety) for _, m in heartbeat.messages))
    assert wait_for(lambda: any(_draws(m, "ball") for _, m in drawn.messages))

    gone = Marker(ns="ball", id=0, action=Marker.DELETE)
    obstacles.publish(MarkerArray(markers=[gone]))
    assert wait_for(lambda: short() < 2e-3, 10.0), short()  # it goes on to the target
    assert not client.get_safety()["obstacles"]
    for topic in (drawn, heartbeat):
        topic.close()
    node.destroy_publisher(obstacles)


def _draws(msg: MarkerArray, name: str) -> bool:
    shapes = [m for m in msg.markers if m.ns == "cartesio/obstacles"]
    lines = [m for m in msg.markers if m.type == Marker.LINE_LIST and m.points]
    return bool(shapes) and bool(lines) and math.isclose(shapes[0].scale.x, 0.12)


def test_malformed_markers_are_refused_by_name_and_the_server_keeps_serving(
    client: RosClient,
) -> None:
    node = client.ros.node
    errors = Topic(client, String, "/cartesian/errors")
    obstacles = matched(node.create_publisher(MarkerArray, "/cartesian/obstacles", 10))
    centre = np.array([0.3, 0.0, 0.3])
    arrow = _sphere("arrow", centre, 0.05)
    arrow.type = Marker.ARROW
    elsewhere = _sphere("elsewhere", centre, 0.05)
    elsewhere.header.frame_id = "panda_link3"
    oval = _sphere("oval", centre, 0.05)
    oval.scale.z = 0.3
    far = _sphere("far", np.array([1e5, 0.0, 0.0]), 0.05)
    nan = _sphere("nan", np.array([math.nan, 0.0, 0.0]), 0.05)
    tilted = _sphere("tilted", centre, 0.05)
    tilted.pose.orientation.w = 3.0  # not a unit quaternion
    for marker in (arrow, elsewhere, oval, far, nan, tilted):
        obstacles.publish(MarkerArray(markers=[marker]))
    expected = (
        "marker 'arrow': type 0 is not an obstacle shape",
        "marker 'elsewhere' is in frame 'panda_link3'",
        "marker 'oval': a sphere needs equal scales",
        "shape 'far' pose[0]",
        "shape 'nan' pose[0]",
        "shape 'tilted' pose must end with a unit quaternion",
    )
    wait_for_rejections(errors, expected)
    assert not client.get_safety()["obstacles"]  # none of them was added
    assert client.get_task("Hand").get_task_state() in ("online", "reaching")
    errors.close()
    node.destroy_publisher(obstacles)
