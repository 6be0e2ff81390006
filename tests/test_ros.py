"""ROS 2 server and client: two real processes over loopback DDS, no mocks.

The server runs as ``python -m cartesio_cli.ros.server`` in a subprocess (the same function
``cartesio run --ros`` uses); this process is the client. Every process gets discovery
restricted to this host, a domain id unique to this run and a temporary log folder.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from ros_harness import (  # first: it skips this module where ROS 2 is missing
    PANDA_STACK,
    Topic,
    call_service,
    connected,
    home,
    matched,
    pose_stamped,
    ros_env,
    server_process,
    use_ros_env,
    wait_for,
    wait_for_rejections,
)

# isort: split
from cartesio_msgs.srv import LoadController, SetBaseLink, SetControlMode
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool
from tf2_msgs.msg import TFMessage

from cartesio_cli.errors import CartesioError
from cartesio_cli.ros import RosClient
from cartesio_cli.ros.transport import wait_future
from cartesio_cli.runtime.commands import Command

DOMAIN_ID = 1 + os.getpid() % 100


@pytest.fixture(scope="module")
def ros_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    folder = tmp_path_factory.mktemp("ros")
    use_ros_env(folder, DOMAIN_ID)
    yield folder


@pytest.fixture(scope="module")
def server(ros_dir: Path) -> Iterator[subprocess.Popen[str]]:
    with server_process(ros_dir, DOMAIN_ID) as (process, _lines):
        yield process


@pytest.fixture(scope="module")
def client(server: subprocess.Popen[str]) -> Iterator[RosClient]:
    with connected(DOMAIN_ID) as c:
        yield c


# ---------------------------------------------------------------------- tests
def test_the_api_is_generated_from_the_stack(client: RosClient) -> None:
    from cartesio_cli.ros.introspect import wait_for_graph

    assert client.get_task_list() == ["Hand", "Postural"]
    graph = wait_for_graph(client.ros.node, settle=0.3, timeout=10.0)
    for topic, kind in [
        ("/cartesian/Hand/reference", "geometry_msgs/msg/PoseStamped"),
        ("/cartesian/Hand/velocity_reference", "geometry_msgs/msg/TwistStamped"),
        ("/cartesian/Hand/current_reference", "geometry_msgs/msg/PoseStamped"),
        ("/cartesian/Hand/task_error", "cartesio_msgs/msg/TaskError"),
        ("/cartesian/Postural/reference", "sensor_msgs/msg/JointState"),
        ("/cartesian/solution", "sensor_msgs/msg/JointState"),
        ("/cartesian/com_position", "geometry_msgs/msg/PointStamped"),
        ("/cartesian/heartbeat", "cartesio_msgs/msg/Heartbeat"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
        ("/robot_description", "std_msgs/msg/String"),
    ]:
        assert graph.topics.get(topic) == [kind], topic
    for service in [
        "/cartesian/Hand/set_active",
        "/cartesian/Hand/set_base_link",
        "/cartesian/Hand/set_control_mode",
        "/cartesian/Hand/get_task_properties",
        "/cartesian/get_task_list",
        "/cartesian/load_controller",
        "/cartesian/reset",
        "/cartesian/set_parameters",
    ]:
        assert service in graph.services, service
    assert graph.actions == {"/cartesian/Hand/reach": "cartesio_msgs/action/Reach"}


def test_solution_and_tf_arrive_at_the_configured_rate_and_tf_static_is_latched(
    client: RosClient,
) -> None:
    solution = Topic(client, JointState, "/cartesian/solution", 1000)
    tf = Topic(client, TFMessage, "/tf")
    solution.wait(10)
    tf.wait(2)
    solution.clear()
    tf.clear()
    tick0, t0 = client.get_state().tick, time.monotonic()
    time.sleep(1.5)
    ticks, seconds = client.get_state().tick - tick0, time.monotonic() - t0
    n_solution, n_tf = len(solution.messages), len(tf.messages)
    solution.close()
    tf.close()
    # One solution per control tick (1 kHz), /tf at 100 Hz: counted against the ticks the
    # loop really made, since a loaded machine may run it slower than real time.
    assert ticks / seconds > 400, f"the loop ran at {ticks / seconds:.0f} Hz"
    assert n_solution >= 0.9 * ticks, (n_solution, ticks)
    assert abs(n_tf - ticks / 10) <= 0.1 * ticks / 10 + 3, (n_tf, ticks)
    names = {t.child_frame_id for _, m in tf.messages[:1] for t in m.transforms}
    assert {"ci/panda_link1", "ci/panda_link7"} <= names

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    late = Topic(client, TFMessage, "/tf_static", latched)  # the server started long ago
    static = late.wait(1)[0]
    late.close()
    edges = {(t.header.frame_id, t.child_frame_id) for t in static.transforms}
    assert ("ci/world", "ci/panda_link0") in edges
    assert ("ci/panda_hand", "ci/panda_hand_tcp") in edges
    # A viewer shows the robot from /robot_description: links named like the TF frames.
    late = Topic(client, String, "/robot_description", latched)
    urdf = late.wait(1)[0].data
    late.close()
    assert '<link name="ci/panda_link0"' in urdf and '<link name="ci/panda_hand_tcp"' in urdf
    assert 'filename="file:///' in urdf and "package://" not in urdf


def test_a_reference_topic_moves_the_task(client: RosClient) -> None:
    hand = home(client)
    solution = Topic(client, JointState, "/cartesian/solution", 1000)
    start = hand.get_current_pose()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.04, -0.03, -0.05]))
    publisher = matched(
        client.ros.node.create_publisher(PoseStamped, "/cartesian/Hand/reference", 10)
    )
    publisher.publish(pose_stamped(goal))
    assert wait_for(lambda: client.get_task("Hand").get_task_state() == "reaching", 5.0)
    assert hand.wait_reach(10.0)
    assert wait_for(
        lambda: np.linalg.norm(hand.get_current_pose().translation - goal.translation) < 1e-4
    )
    moving = [max(abs(v) for v in m.velocity) for _, m in solution.messages]
    solution.close()
    assert max(moving) > 1e-2  # the motion is visible on `solution`
    client.ros.node.destroy_publisher(publisher)


def test_the_python_api_works_remotely(client: RosClient) -> None:
    hand = home(client)
    start = hand.get_current_pose()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.05, 0.0]))
    hand.set_pose_reference(goal)
    assert hand.get_task_state() == "reaching"  # the call returns once its effect is visible
    assert hand.wait_reach(10.0)
    reference, twist = hand.get_pose_reference()
    assert np.allclose(reference.translation, goal.translation, atol=1e-9)
    assert np.allclose(twist, 0.0)
    hand.set_pose_reference(start)
    assert hand.wait_reach(10.0)


def test_the_reach_action_passes_three_waypoints(client: RosClient) -> None:
    hand = home(client)
    start = hand.get_current_pose()
    turn = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.2), np.zeros(3))
    waypoints = [
        (0.5, pin.SE3(start.rotation, start.translation + [0.05, 0.0, 0.0])),
        (1.0, pin.SE3(turn.rotation @ start.rotation, start.translation + [0.05, 0.05, 0.0])),
        (1.5, pin.SE3(start.rotation, start.translation + [0.0, 0.05, -0.05])),
    ]
    segments: list[int] = []
    result = hand.reach(waypoints, feedback=lambda f: segments.append(f.current_segment_id))
    assert result.position_error < 1e-3 and result.orientation_error < 1e-3
    assert np.linalg.norm(result.final_pose.translation - waypoints[-1][1].translation) < 1e-3
    assert {0, 1, 2} <= set(segments)
    # incremental: relative to the reference at the start
    back = hand.reach([(0.5, pin.SE3(np.eye(3), np.array([0.0, -0.05, 0.05])))], incremental=True)
    assert np.linalg.norm(back.final_pose.translation - start.translation) < 1e-3


def test_velocity_references_move_the_task_in_velocity_mode(client: RosClient) -> None:
    hand = home(client)
    mode = SetControlMode.Request(ctrl_mode="velocity")
    assert call_service(client, SetControlMode, "/cartesian/Hand/set_control_mode", mode).success
    assert wait_for(lambda: hand.get_control_mode() == "velocity")
    start = hand.get_current_pose().translation.copy()
    publisher = client.ros.node.create_publisher(
        TwistStamped, "/cartesian/Hand/velocity_reference", 10
    )
    msg = TwistStamped()
    msg.header.frame_id = "world"
    msg.twist.linear.z = 0.1
    tick0 = client.get_state().tick
    while client.get_state().tick - tick0 < 400:  # 0.4 s of control time at 0.1 m/s
        msg.header.stamp = client.ros.node.get_clock().now().to_msg()
        publisher.publish(msg)
        time.sleep(0.02)
    client.ros.node.destroy_publisher(publisher)
    assert hand.wait_reach(5.0)  # the command expires (TTL) and the task brakes to rest
    moved = hand.get_current_pose().translation - start
    assert 0.02 < moved[2] < 0.08 and abs(moved[0]) < 5e-3 and abs(moved[1]) < 5e-3
    # a pose reference in velocity mode is refused, with the reason
    with pytest.raises(CartesioError, match="need position mode"):
        hand.set_pose_reference(hand.get_current_pose())
    mode = SetControlMode.Request(ctrl_mode="position")
    assert call_service(client, SetControlMode, "/cartesian/Hand/set_control_mode", mode).success


def test_set_active_releases_the_task_as_seen_on_the_solution(client: RosClient) -> None:
    hand = home(client)
    postural = client.get_task("Postural")
    q4 = postural.get_reference_posture()["panda_joint4"]
    off = SetBool.Request(data=False)
    assert call_service(client, SetBool, "/cartesian/Hand/set_active", off).success
    assert wait_for(lambda: not hand.get_active())
    solution = Topic(client, JointState, "/cartesian/solution", 1000)
    postural.stream_reference_posture({"panda_joint4": q4 + 0.3})
    joint4 = lambda: solution.wait(1)[-1].position[3]  # noqa: E731
    assert wait_for(lambda: abs(joint4() - (q4 + 0.3)) < 1e-3, 10.0), joint4()
    solution.close()
    on = SetBool.Request(data=True)
    assert call_service(client, SetBool, "/cartesian/Hand/set_active", on).success
    postural.set_reference_posture({"panda_joint4": q4})
    assert wait_for(lambda: hand.get_active())


def test_set_base_link_reexpresses_the_task_without_moving(client: RosClient) -> None:
    hand = home(client)
    reference = hand.get_pose_reference()[0]
    request = SetBaseLink.Request(base_link="panda_link0")
    assert call_service(client, SetBaseLink, "/cartesian/Hand/set_base_link", request).success
    current = Topic(client, PoseStamped, "/cartesian/Hand/current_reference")
    assert wait_for(lambda: current.wait(1)[-1].header.frame_id == "ci/panda_link0")
    # the client reads /cartesian/state, published on its own (staggered) ticks
    assert wait_for(lambda: hand.get_base_link() == "panda_link0"), hand.get_base_link()
    bad = SetBaseLink.Request(base_link="panda_link99")
    answer = call_service(client, SetBaseLink, "/cartesian/Hand/set_base_link", bad)
    assert not answer.success and "unknown base link 'panda_link99'" in answer.message
    # the reference is re-expressed, the robot does not move (panda_link0 is at the origin)
    assert np.allclose(hand.get_pose_reference()[0].homogeneous, reference.homogeneous)
    assert max(abs(client.get_state().v)) < 1e-3
    current.close()
    hand.set_base_link("world")


def test_task_properties_are_ros_parameters(client: RosClient) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    hand = home(client)
    parameters = AsyncParameterClient(client.ros.node, "/cartesian")
    assert parameters.wait_for_services(10.0)

    def set_parameter(name: str, value: Any) -> Any:
        future = parameters.set_parameters([Parameter(name, value=value)])
        assert wait_future(future, 10.0)
        return future.result().results[0]

    assert set_parameter("Hand.lambda", 0.25).successful
    assert wait_for(lambda: math.isclose(hand.get_lambda(), 0.25))
    assert set_parameter("Hand.weight", [2.0]).successful
    assert wait_for(lambda: np.allclose(hand.get_weight(), 2.0))
    refused = set_parameter("Hand.control_mode", "sideways")
    assert not refused.successful and "got 'sideways'" in refused.reason
    assert not set_parameter("Hand.lambda", -1.0).successful
    # changed another way: the parameter follows
    hand.set_lambda(0.1)
    hand.set_weight(1.0)

    def parameter_lambda() -> float:
        future = parameters.get_parameters(["Hand.lambda"])
        assert wait_future(future, 10.0)
        return float(future.result().values[0].double_value)

    assert wait_for(lambda: math.isclose(parameter_lambda(), 0.1), 5.0)


def test_load_controller_swaps_the_running_controller(client: RosClient) -> None:
    hand = home(client)
    hand.set_velocity_limits(0.02, 0.2)  # a slow motion, stopped half way by the swap
    start = hand.get_current_pose()
    hand.set_pose_reference(pin.SE3(start.rotation, start.translation + [0.0, 0.0, -0.1]))
    solution = Topic(client, JointState, "/cartesian/solution", 1000)
    moved = lambda: np.linalg.norm(hand.get_current_pose().translation - start.translation)  # noqa: E731
    assert wait_for(lambda: moved() > 0.01)
    request = LoadController.Request(controller_name="ik")
    assert call_service(client, LoadController, "/cartesian/load_controller", request).success
    # the new controller holds where the robot is: the motion stops
    assert wait_for(lambda: max(abs(v) for v in solution.wait(1)[-1].velocity) < 1e-6, 5.0)
    solution.close()
    assert wait_for(lambda: hand.get_task_state() == "online")
    assert 0.01 < moved() < 0.09
    unknown = LoadController.Request(controller_name="telepathy")
    answer = call_service(client, LoadController, "/cartesian/load_controller", unknown)
    assert not answer.success and "unknown controller 'telepathy'" in answer.message
    assert client.load_controller("ik") == "ik"
    hand.set_pose_reference(start)  # the new controller has default limits again
    assert hand.wait_reach(10.0)


def test_malformed_input_is_rejected_and_the_server_keeps_running(client: RosClient) -> None:
    hand = home(client)
    errors = Topic(client, String, "/cartesian/errors")
    before = hand.get_pose_reference()[0]
    reference = matched(
        client.ros.node.create_publisher(PoseStamped, "/cartesian/Hand/reference", 10)
    )
    nan = pose_stamped(before)
    nan.pose.position.x = float("nan")
    zero = pose_stamped(before)
    zero.pose.orientation.x = zero.pose.orientation.y = 0.0
    zero.pose.orientation.z = zero.pose.orientation.w = 0.0
    other_frame = pose_stamped(before)
    other_frame.header.frame_id = "panda_link3"
    for msg in (nan, zero, other_frame):
        reference.publish(msg)
        time.sleep(0.05)
    posture = matched(
        client.ros.node.create_publisher(JointState, "/cartesian/Postural/reference", 10)
    )
    posture.publish(JointState(name=["panda_joint42"], position=[0.1]))
    posture.publish(JointState(name=["panda_joint1", "panda_joint2"], position=[0.1]))
    expected = (
        "pose position[0] must be a finite number",
        "is not unit",
        "is in frame 'panda_link3'",
        "unknown joint 'panda_joint42'",
        "2 names but 1 positions",
    )
    wait_for_rejections(errors, expected)
    client.ros.node.destroy_publisher(reference)
    client.ros.node.destroy_publisher(posture)

    with pytest.raises(CartesioError, match="not unit"):
        pose = {"position": [0.3, 0.0, 0.5], "quaternion": [0.0, 0.0, 0.0, 2.0]}
        client.call(Command("set_waypoints", "Hand", {"waypoints": [[1.0, pose]]}))
    with pytest.raises(CartesioError, match="unknown frame 'nowhere'"):
        hand.set_control_mode("velocity")
        hand.set_velocity_reference([0.0] * 6, frame="nowhere")
    hand.set_control_mode("position")
    with pytest.raises(CartesioError, match="unknown task 'Hnd'"):
        client.get_task("Hnd")
    with pytest.raises(CartesioError, match="unknown task 'Elbow'"):
        client.call(Command("abort", "Elbow"))
    with pytest.raises(CartesioError, match="unknown joint 'elbow'"):
        client.get_task("Postural").set_reference_posture({"elbow": 0.0})
    with pytest.raises(CartesioError, match="must be a finite number"):
        hand.reach([(0.5, pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])))])
    with pytest.raises(CartesioError, match="as many times as frames"):
        from cartesio_msgs.action import Reach

        goal = Reach.Goal(frames=[pose_stamped(before).pose], time=[])
        action = client.action_client("Hand")
        sent = action.send_goal_async(goal)
        assert wait_future(sent, 10.0)
        done = sent.result().get_result_async()
        assert wait_future(done, 10.0)
        raise CartesioError(done.result().result.message)

    # the server kept running, the reference did not move, no limit was violated
    tick = client.get_state().tick
    assert client.transport.wait_for_tick(tick + 50, 5.0) is not None
    assert np.allclose(hand.get_pose_reference()[0].homogeneous, before.homogeneous)
    assert wait_for(lambda: client.heartbeat is not None and client.heartbeat.tick > tick, 5.0)
    heartbeat = client.heartbeat
    assert heartbeat.rejected_commands >= 10
    assert heartbeat.position_limit_violations == 0 and heartbeat.velocity_limit_violations == 0
    errors.close()


def test_the_cli_lists_echoes_and_calls(client: RosClient, ros_dir: Path) -> None:
    env = ros_env(ros_dir / "log", DOMAIN_ID)
    run = lambda *args: subprocess.run(  # noqa: E731
        [sys.executable, "-m", "cartesio_cli.ros.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    for _ in range(3):  # DDS discovery is incremental: a slow participant may come later
        listing = run("list", "--json", "--wait", "10", "--domain-id", str(DOMAIN_ID))
        assert listing.returncode == 0, listing.stderr
        graph = json.loads(listing.stdout)
        if "/cartesian" in graph["nodes"]:
            break
    assert "/cartesian" in graph["nodes"], graph["nodes"]
    assert graph["topics"]["/cartesian/solution"] == ["sensor_msgs/msg/JointState"]
    assert "/cartesian/Hand/reach" in graph["actions"]
    echo = run("echo", "/cartesian/Hand/current_reference", "--once", "--json")
    assert echo.returncode == 0, echo.stderr
    assert json.loads(echo.stdout.splitlines()[0])["header"]["frame_id"] == "ci/world"
    called = run("call", "/cartesian/Hand/set_control_mode", "{ctrl_mode: flying}", "--json")
    assert called.returncode == 1, called.stderr
    assert "control mode must be one of" in json.loads(called.stdout)["message"]


def test_a_reach_goal_can_be_canceled(client: RosClient) -> None:
    from action_msgs.msg import GoalStatus
    from cartesio_msgs.action import Reach

    from cartesio_cli.ros.conversions import pose_msg

    hand = home(client)
    start = hand.get_current_pose()
    goal = Reach.Goal(
        frames=[pose_msg(pin.SE3(start.rotation, start.translation + [0.0, 0.0, 0.1]))],
        time=[1.5],
    )
    action = client.action_client("Hand")
    sent = action.send_goal_async(goal)
    assert wait_future(sent, 10.0) and sent.result().accepted
    assert wait_for(lambda: hand.get_task_state() == "reaching")
    tick = client.get_state().tick
    assert client.transport.wait_for_tick(tick + 500, 10.0) is not None  # a third of the way
    assert wait_future(sent.result().cancel_goal_async(), 10.0)
    done = sent.result().get_result_async()
    assert wait_future(done, 10.0)
    assert done.result().status == GoalStatus.STATUS_CANCELED
    assert hand.wait_reach(5.0)  # braked to rest
    moved = np.linalg.norm(hand.get_current_pose().translation - start.translation)
    assert 1e-3 < moved < 0.09
    hand.set_pose_reference(start)
    assert hand.wait_reach(10.0)


def test_the_server_shuts_down_cleanly_on_sigterm(ros_dir: Path) -> None:
    stack = ros_dir / "panda_sigterm.yaml"
    stack.write_text(yaml.safe_dump(PANDA_STACK))
    env = ros_env(ros_dir / "log", DOMAIN_ID)
    env["ROS_DOMAIN_ID"] = str(1 + (DOMAIN_ID + 50) % 100)  # not the main server's graph
    process = subprocess.Popen(
        [sys.executable, "-m", "cartesio_cli.ros.server", str(stack), "--duration", "120"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        assert "server ready" in line, line
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5)
    assert process.returncode == 0, output
    timing = json.loads(output.split("timing: ", 1)[1].splitlines()[0])
    assert timing["ticks"] > 0
