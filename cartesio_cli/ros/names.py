"""ROS 2 names of the Cartesian API (CartesI/O's, under ``/cartesian``)."""

from __future__ import annotations

import re

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.tf_tree import TF_PREFIX, WORLD_FRAME, tf_frame  # noqa: F401 - re-exported

NAMESPACE = "/cartesian"
NODE_NAME = "cartesian"  # the server node: its parameters are /cartesian/<task>.<property>
STREAMS_NODE_NAME = "cartesian_references"  # the reference subscriptions (events executor)

# Global topics and services.
SOLUTION = f"{NAMESPACE}/solution"
STATE = f"{NAMESPACE}/state"
COM_POSITION = f"{NAMESPACE}/com_position"
HEARTBEAT = f"{NAMESPACE}/heartbeat"
ERRORS = f"{NAMESPACE}/errors"
GET_TASK_LIST = f"{NAMESPACE}/get_task_list"
LOAD_CONTROLLER = f"{NAMESPACE}/load_controller"
RESET = f"{NAMESPACE}/reset"
COMMAND = f"{NAMESPACE}/command"
OBSTACLES = f"{NAMESPACE}/obstacles"  # visualization_msgs/MarkerArray in (ros/obstacles.py)
COLLISION_MARKERS = f"{NAMESPACE}/collision_markers"  # MarkerArray out: obstacles, pairs
TF = "/tf"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "/robot_description"  # the URDF for viewers (RViz, Foxglove), latched

# Per-task leaves: /cartesian/<task>/<leaf>.
REFERENCE = "reference"
VELOCITY_REFERENCE = "velocity_reference"
CURRENT_REFERENCE = "current_reference"
CURRENT_VELOCITY_REFERENCE = "current_velocity_reference"
FORCE_REFERENCE = "force_reference"  # CartesI/O's Interaction topic
CURRENT_FORCE_REFERENCE = "current_force_reference"
TASK_ERROR = "task_error"
REACH = "reach"
SET_ACTIVE = "set_active"
SET_BASE_LINK = "set_base_link"
SET_CONTROL_MODE = "set_control_mode"
GET_TASK_PROPERTIES = "get_task_properties"

# Task properties exposed as parameters "<task>.<property>".
PROPERTIES = ("active", "lambda", "weight", "base_link", "control_mode")

_VALID = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def task_topic(task: str, leaf: str) -> str:
    """``/cartesian/<task>/<leaf>``."""
    return f"{NAMESPACE}/{task}/{leaf}"


def check_task_name(task: str) -> None:
    """A task label must be usable as a ROS 2 name token."""
    if not _VALID.match(task):
        raise CartesioError(
            "a task name must be a letter then letters, digits or '_' to be used as a ROS 2 name",
            task=task,
        )
