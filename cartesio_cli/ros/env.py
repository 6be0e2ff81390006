"""Network hygiene and the rclpy import: every ROS process of cartesio goes through here.

DDS discovery stays on this host unless ``subnet`` is asked for
(``ROS_AUTOMATIC_DISCOVERY_RANGE``; Kilted ignores the older ``ROS_LOCALHOST_ONLY``), and the
domain id is explicit. The variables must be set before ``rclpy.init()``.
"""

from __future__ import annotations

import os
from types import ModuleType

from cartesio_cli.errors import CartesioError

SETUP_HINT = "install it with scripts/setup_ros.sh"


def configure_environment(domain_id: int | None = None, subnet: bool = False) -> None:
    """Restrict discovery to this host (or the subnet) and set the DDS domain id."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if subnet else "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; would only print a warning
    if domain_id is not None:
        if isinstance(domain_id, bool) or not 0 <= int(domain_id) <= 232:
            raise CartesioError(f"ROS_DOMAIN_ID must be in 0..232, got {domain_id}")
        os.environ["ROS_DOMAIN_ID"] = str(int(domain_id))


def import_rclpy() -> ModuleType:
    """``rclpy`` with the project's interfaces, or one clear error saying how to get them."""
    try:
        import cartesio_msgs.msg  # noqa: F401 - built by scripts/setup_ros.sh
        import rclpy
        import tf2_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise CartesioError(f"ROS 2 is not available ({exc}): {SETUP_HINT}") from None
    return rclpy


def ros_available() -> str | None:
    """None when rclpy and the interfaces import, else the reason they do not."""
    try:
        import_rclpy()
    except CartesioError as exc:
        return exc.message
    return None
