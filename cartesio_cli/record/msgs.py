"""Message types of a recording: ROS 2 standard ones and cartesio's own (``cartesio_msgs``).

The project's types are read from ``interfaces/cartesio_msgs/msg/*.msg`` (the definitions the
ROS 2 package is built from), registered in a rosbags typestore next to the standard ones
(Kilted), and written into every bag with their definitions, so any reader (rosbags'
``AnyReader`` with an empty typestore, ``mcap`` with the ROS 2 decoder, Foxglove,
``ros2 bag``) decodes them without this package.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from cartesio_cli.shipped import msg_definitions

PACKAGE = "cartesio_msgs"


def own_type(name: str) -> str:
    """The full type name of one of cartesio's own messages: ``cartesio_msgs/msg/<name>``."""
    return f"{PACKAGE}/msg/{name}"


#: ``.msg`` text of cartesio's own message types, by short name: the very files the ROS 2
#: package ``cartesio_msgs`` is built from (``interfaces/cartesio_msgs/msg``), so a bag and a
#: live topic of the same type name always have the same schema.
DEFINITIONS: dict[str, str] = msg_definitions(PACKAGE)

COMMAND = own_type("Command")
TASK_STATE = own_type("TaskState")
ROBOT_STATE = own_type("RobotState")
LOOP_TIMING = own_type("LoopTiming")
BEHAVIOR_TRANSITION = own_type("BehaviorTransition")
CONTACT_FORCES = own_type("ContactForces")
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"


@cache
def typestore() -> Typestore:
    """Kilted's standard types plus ``cartesio_msgs`` (built once)."""
    store = get_typestore(Stores.ROS2_KILTED)
    types = {}
    for name, text in DEFINITIONS.items():
        types.update(get_types_from_msg(text, own_type(name)))
    store.register(types)
    return store


def definition(msgtype: str) -> tuple[str, str]:
    """The full ``ros2msg`` definition (with dependencies) and RIHS01 hash of a type."""
    store = typestore()
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)
