"""What the safety rules report to the faces: one plain-data dictionary.

``get_safety`` (a read-only global command) returns :func:`safety_report`; the ROS 2 bridge
publishes it (the heartbeat's ``safety`` lines, ``/cartesian/collision_markers``), the REPL
prints it and the web page draws it.
"""

from __future__ import annotations

from typing import Any

from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.stack.shapes import obstacle_to_dict

#: The commands that change the run-time obstacles (methods of the CartesianInterface).
OBSTACLE_COMMANDS = frozenset({"add_obstacle", "update_obstacle", "remove_obstacle"})


def safety_report(controller: CartesianInterface) -> dict[str, Any]:
    """``{"status": [sentence per acting rule], "obstacles": [run-time shapes],
    "pairs": [closest pairs with witness points]}`` of the controller's last tick."""
    return {
        "status": controller.safety_status(),
        "obstacles": [obstacle_to_dict(o) for o in controller.get_obstacles()],
        "pairs": controller.collision_witnesses(),
    }
