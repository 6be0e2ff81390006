"""``RosClient``: the CartesianInterface API of a remote cartesio server, over ROS 2.

It is the runtime's :class:`CartesianClient` on a :class:`RosTransport`, so code written
against a local runner works unchanged::

    with RosClient(domain_id=42) as client:
        hand = client.get_task("Hand")
        hand.set_pose_reference(goal)
        hand.wait_reach(5.0)

Task proxies add what only the ROS API has: the ``reach`` action (timed waypoints with
feedback and final errors) and fire-and-forget streaming of references on the topics.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.ros import names
from cartesio_cli.ros.node import RosNode
from cartesio_cli.ros.transport import RosTransport, wait_future
from cartesio_cli.runtime.client import CartesianClient, TaskProxy


@dataclass(frozen=True)
class ReachResult:
    """How a reach goal ended."""

    final_pose: pin.SE3
    position_error: float  # m
    orientation_error: float  # rad


class RosTaskProxy(TaskProxy):
    """A task of a remote server: the common API plus the reach action and streaming."""

    _client: RosClient

    def reach(
        self,
        waypoints: Sequence[tuple[float, pin.SE3]],
        incremental: bool = False,
        timeout: float | None = None,
        feedback: Callable[[Any], None] | None = None,
    ) -> ReachResult:
        """Send a reach goal and wait for its end; raises :class:`CartesioError` on failure."""
        from cartesio_msgs.action import Reach

        from cartesio_cli.ros.conversions import pose_from_msg, pose_msg

        goal = Reach.Goal(
            frames=[pose_msg(p) for _, p in waypoints],
            time=[float(t) for t, _ in waypoints],
            incremental=bool(incremental),
        )
        wait = timeout or (max((t for t, _ in waypoints), default=0.0) + 15.0)
        action = self._client.action_client(self.name)
        if not action.wait_for_server(timeout_sec=self._client.timeout):
            raise CartesioError("the reach action server is not available", task=self.name)
        sent = action.send_goal_async(
            goal, feedback_callback=(lambda m: feedback(m.feedback)) if feedback else None
        )
        if not wait_future(sent, self._client.timeout) or sent.result() is None:
            raise CartesioError("the reach goal was not answered", task=self.name)
        handle = sent.result()
        if not handle.accepted:
            raise CartesioError("the reach goal was rejected", task=self.name)
        done = handle.get_result_async()
        if not wait_future(done, wait):
            handle.cancel_goal_async()
            raise CartesioError(f"reach did not finish within {wait:g} s", task=self.name)
        outcome = done.result()
        result = outcome.result
        if not result.success:
            raise CartesioError(result.message or f"reach ended with status {outcome.status}")
        return ReachResult(
            pose_from_msg(result.final_frame),
            float(result.position_error_norm),
            float(result.orientation_error_angle),
        )

    # ------------------------------------------------------------------ streaming
    def _publish(self, msg_type: Any, leaf: str, msg: Any) -> None:
        self._client.transport.publisher(msg_type, names.task_topic(self.name, leaf)).publish(msg)

    def stream_pose_reference(self, pose: pin.SE3) -> None:
        """Publish a pose reference on ``<task>/reference`` (no answer; errors go to
        ``/cartesian/errors``)."""
        from geometry_msgs.msg import PoseStamped

        from cartesio_cli.ros.conversions import pose_msg, stamp_now

        msg = PoseStamped(pose=pose_msg(pose))
        msg.header.stamp = stamp_now()
        self._publish(PoseStamped, names.REFERENCE, msg)

    def stream_velocity_reference(self, twist: Sequence[float], frame: str | None = None) -> None:
        """Publish a twist on ``<task>/velocity_reference`` (velocity mode)."""
        from geometry_msgs.msg import TwistStamped

        from cartesio_cli.ros.conversions import stamp_now, twist_msg

        msg = TwistStamped(twist=twist_msg(np.asarray(twist, dtype=float)))
        msg.header.stamp = stamp_now()
        msg.header.frame_id = frame or ""
        self._publish(TwistStamped, names.VELOCITY_REFERENCE, msg)

    def stream_force_reference(self, wrench: Sequence[float]) -> None:
        """Publish a force reference on ``<task>/force_reference`` (WrenchStamped, world)."""
        from geometry_msgs.msg import WrenchStamped

        from cartesio_cli.ros.conversions import stamp_now, wrench_msg

        msg = WrenchStamped(wrench=wrench_msg(np.asarray(wrench, dtype=float)))
        msg.header.stamp = stamp_now()
        self._publish(WrenchStamped, names.FORCE_REFERENCE, msg)

    def stream_reference_posture(self, posture: dict[str, float]) -> None:
        """Publish a posture on ``<task>/reference`` (JointState)."""
        from sensor_msgs.msg import JointState

        from cartesio_cli.ros.conversions import posture_msg, stamp_now

        self._publish(JointState, names.REFERENCE, posture_msg(posture, stamp_now()))


class RosClient(CartesianClient):
    """A :class:`CartesianClient` connected to a cartesio server through ROS 2."""

    transport: RosTransport

    def __init__(
        self,
        domain_id: int | None = None,
        subnet: bool = False,
        timeout: float = 5.0,
        connect_timeout: float = 10.0,
        node_name: str | None = None,
    ) -> None:
        self.ros = RosNode(
            node_name or f"cartesio_client_{os.getpid()}_{id(self) % 10000}",
            domain_id=domain_id,
            subnet=subnet,
            events=True,
            start_parameter_services=False,
        )
        try:
            transport = RosTransport(self.ros)
            self.ros.start()
            transport.wait_for_server(connect_timeout)
        except BaseException:
            self.ros.close()
            raise
        super().__init__(transport, timeout)
        self._actions: dict[str, Any] = {}

    def get_task(self, name: str) -> RosTaskProxy:
        """A proxy for the task ``name``."""
        tasks = self._fresh_snapshot().tasks
        if name not in tasks:
            raise unknown_name_error("task", name, list(tasks))
        proxy = self._proxies.get(name)
        if not isinstance(proxy, RosTaskProxy):
            proxy = self._proxies[name] = RosTaskProxy(self, name)
        return proxy

    def action_client(self, task: str) -> Any:
        """The (cached) reach action client of a task."""
        from cartesio_msgs.action import Reach

        client = self._actions.get(task)
        if client is None:
            topic = names.task_topic(task, names.REACH)
            client = self._actions[task] = _action_client(self.ros.node, Reach, topic)
        return client

    @property
    def heartbeat(self) -> Any:
        """The server's latest heartbeat (loop timing, rejected inputs), or None."""
        return self.transport.heartbeat

    def close(self) -> None:
        """Leave the ROS graph (idempotent)."""
        for action in self._actions.values():
            action.destroy()
        self._actions.clear()
        self.ros.close()

    def __enter__(self) -> RosClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _action_client(node: Any, action: Any, topic: str) -> Any:
    """An rclpy ``ActionClient`` that can be created while the node spins in another thread.

    rclpy registers the client with the node before it creates the lock its callbacks take,
    so a spinning executor can call it first ("'ActionClient' object has no attribute
    '_lock'") and the goal is never sent: the lock exists before it is registered here.
    """
    from rclpy.action import ActionClient

    class SpinSafeActionClient(ActionClient):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self._lock = threading.Lock()
            super().__init__(*args, **kwargs)

    return SpinSafeActionClient(node, action, topic)
