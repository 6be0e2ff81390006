"""Message types of a recording: ROS 2 standard ones and cartesio's own (``cartesio_msgs``).

The project's types are defined here as ``.msg`` text, registered in a rosbags typestore
next to the standard ones (Kilted), and written into every bag with their definitions, so
any reader (rosbags' ``AnyReader`` with an empty typestore, ``mcap`` with the ROS 2 decoder,
Foxglove, ``ros2 bag``) decodes them without this package.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

PACKAGE = "cartesio_msgs"

#: ``.msg`` text of cartesio's own message types, by short name.
DEFINITIONS: dict[str, str] = {
    "Command": """\
# One command applied by the control loop (to re-issue it on replay).
builtin_interfaces/Time stamp   # control time at which it was applied
uint64 tick                     # index of the tick that applied it
string source                   # api, ros, repl, behavior, web, ...
string task                     # empty for global commands
string method
string json                     # cartesio_cli.runtime.commands.Command.to_json()
string error                    # empty when it succeeded
""",
    "TaskState": """\
# One task at one tick. Poses are in header.frame_id (the task's base link).
std_msgs/Header header
string name
string kind                     # Cartesian, Com, Postural, Gaze, Subtask
string distal_link
bool active
string control_mode             # position, velocity, disabled
string state                    # online, reaching
float64 gain                    # the task's lambda
float64[] weight
float64[] error                 # the selected rows of the task error
bool has_pose                   # whether reference, pose and velocity_reference are set
geometry_msgs/Pose reference
geometry_msgs/Pose pose
geometry_msgs/Twist velocity_reference
""",
    "RobotState": """\
# The controller's state after a tick, besides the joints (see /joint_states).
std_msgs/Header header
uint64 tick
string controller
string solver_status
bool floating_base
geometry_msgs/Pose base         # floating base in the world (identity on a fixed base)
geometry_msgs/Twist base_twist  # in the base frame (VIRTUALJOINT_1..6)
geometry_msgs/Point com
""",
    "LoopTiming": """\
# Timing of one control tick (wall clock).
std_msgs/Header header
uint64 tick
float64 period                  # seconds since the previous recorded tick ended, per tick
float64 compute                 # seconds the tick computed
float64 nominal_period          # the control period
""",
    "BehaviorTransition": """\
# A state machine of a behaviour changed state.
builtin_interfaces/Time stamp
string machine
string source
string target
string event
""",
    "ContactForces": """\
# Simulated contact forces summed per body pair: body1 exerts force[i] on body2 (world, N).
std_msgs/Header header
string[] body1
string[] body2
geometry_msgs/Vector3[] force
""",
}

COMMAND = f"{PACKAGE}/msg/Command"
TASK_STATE = f"{PACKAGE}/msg/TaskState"
ROBOT_STATE = f"{PACKAGE}/msg/RobotState"
LOOP_TIMING = f"{PACKAGE}/msg/LoopTiming"
BEHAVIOR_TRANSITION = f"{PACKAGE}/msg/BehaviorTransition"
CONTACT_FORCES = f"{PACKAGE}/msg/ContactForces"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"


@cache
def typestore() -> Typestore:
    """Kilted's standard types plus ``cartesio_msgs`` (built once)."""
    store = get_typestore(Stores.ROS2_KILTED)
    for name, text in DEFINITIONS.items():
        store.register(get_types_from_msg(text, f"{PACKAGE}/msg/{name}"))
    return store


def definition(msgtype: str) -> tuple[str, str]:
    """The full ``ros2msg`` definition (with dependencies) and RIHS01 hash of a type."""
    store = typestore()
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)
