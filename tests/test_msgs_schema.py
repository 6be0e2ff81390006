"""One schema per message name: what bags record is what the ROS 2 package was built from.

The recorder reads ``interfaces/cartesio_msgs/msg/*.msg``; ``scripts/setup_ros.sh`` builds the
same files with rosidl. Both hash a type the same way (RIHS01), so equal hashes mean equal
schemas; and a recorded message must decode with the installed ``cartesio_msgs`` classes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from conftest import ROOT, panda_impedance_stack

from cartesio_cli.record import msgs, topics
from cartesio_cli.record.bag import Bag
from cartesio_cli.record.recorder import attach_recorder
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

INSTALLED = Path(sys.prefix) / "share" / "cartesio_msgs" / "msg"
pytestmark = pytest.mark.skipif(
    not INSTALLED.is_dir(), reason="cartesio_msgs is not built (scripts/setup_ros.sh)"
)


def test_every_msg_file_is_what_the_recorder_registers() -> None:
    files = {p.stem for p in (ROOT / "interfaces" / "cartesio_msgs" / "msg").glob("*.msg")}
    assert set(msgs.DEFINITIONS) == files
    for name in (msgs.TASK_STATE, msgs.COMMAND, msgs.ROBOT_STATE, msgs.LOOP_TIMING):
        assert name.rsplit("/", 1)[1] in files


@pytest.mark.parametrize("name", sorted(msgs.DEFINITIONS))
def test_the_recorders_type_hash_is_the_ros_packages(name: str) -> None:
    built = json.loads((INSTALLED / f"{name}.json").read_text())
    own = next(h for h in built["type_hashes"] if h["type_name"] == f"cartesio_msgs/msg/{name}")
    assert msgs.typestore().hash_rihs01(f"cartesio_msgs/msg/{name}") == own["hash_string"]


def test_a_recorded_task_state_decodes_with_the_installed_interfaces(tmp_path: Path) -> None:
    from cartesio_msgs.msg import RobotState, TaskState
    from rclpy.serialization import deserialize_message  # the ROS 2 wheels, no rclpy.init

    session = Session.build(ROOT / "stacks" / "panda.yaml")
    attach_recorder(session, tmp_path / "bag")
    session.run(0.05)
    with Bag(tmp_path / "bag") as bag:
        _, _, raw = next(bag.raw(["/cartesian/EndEffector/state"]))
        _, _, robot_raw = next(bag.raw([topics.STATE]))
    task = deserialize_message(raw, TaskState)
    assert task.name == "EndEffector" and task.type == "Cartesian"
    assert task.base_link == "panda_link0" == task.header.frame_id
    assert task.distal_link == "panda_hand_tcp" and task.control_mode == "position"
    assert task.has_pose and abs(task.task_lambda - 0.05) < 1e-12 and len(task.error) == 6
    o = task.pose.orientation
    assert abs(o.x**2 + o.y**2 + o.z**2 + o.w**2 - 1.0) < 1e-9  # decoded at the right offsets
    state = deserialize_message(robot_raw, RobotState)
    assert state.controller == "ik" and state.solver_status == "ok"


def test_a_recorded_force_reference_decodes_with_the_installed_interfaces(tmp_path: Path) -> None:
    from cartesio_msgs.msg import TaskState
    from rclpy.serialization import deserialize_message

    session = Session.build(problem_from_dict(panda_impedance_stack(400.0), ROOT / "t.yaml"))
    attach_recorder(session, tmp_path / "bag")
    session.loop.controller.get_task("Hand").set_force_reference([8.0, 0.0, -4.0, 0.0, 0.5, 0.0])
    session.run(0.02)
    with Bag(tmp_path / "bag") as bag:
        *_, (_, _, hand) = bag.raw(["/cartesian/Hand/state"])
        _, _, posture = next(bag.raw(["/cartesian/Postural/state"]))
    assert list(deserialize_message(hand, TaskState).force_reference) == [8, 0, -4, 0, 0.5, 0]
    assert len(deserialize_message(posture, TaskState).force_reference) == 0
