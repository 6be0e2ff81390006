"""ROS 2 server and client of the Cartesian API (see docs/ros2.md).

Importing this package does not import rclpy: ``RosClient``, ``serve`` and friends load on
first use, so the rest of cartesio works where ROS 2 is not installed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cartesio_cli.ros.client import ReachResult, RosClient
    from cartesio_cli.ros.server import CartesianServer, ServerConfig, serve

__all__ = ["CartesianServer", "ReachResult", "RosClient", "ServerConfig", "serve"]

_WHERE = {
    "RosClient": "cartesio_cli.ros.client",
    "ReachResult": "cartesio_cli.ros.client",
    "CartesianServer": "cartesio_cli.ros.server",
    "ServerConfig": "cartesio_cli.ros.server",
    "serve": "cartesio_cli.ros.server",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        from cartesio_cli.ros.env import import_rclpy

        import_rclpy()  # one clear error when ROS 2 is missing
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'cartesio_cli.ros' has no attribute '{name}'")
