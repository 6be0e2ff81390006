"""One rclpy context, one node and its executor thread: what every cartesio ROS process runs.

Each :class:`RosNode` has its own ``rclpy.Context`` (so a server and clients can share a
process, as in tests), installs no signal handlers (the caller owns SIGINT/SIGTERM) and
shuts down in the order that leaves no DDS participant or thread behind.
"""

from __future__ import annotations

import threading
from typing import Any

from cartesio_cli.faults import FaultLog
from cartesio_cli.ros.env import configure_environment, import_rclpy


class RosNode:
    """Nodes of one context, each spinning in a daemon thread on its own executor.

    The first node (``name``) gets a single-threaded executor. Nodes added with
    :meth:`add_node` may use rclpy's ``EventsExecutor`` (``events=True``): an order of
    magnitude less overhead per message than rebuilding a wait set, which is what a stream of
    references at kilohertz rates needs; the first executor handles what needs coroutines
    (the reach action) or is rare (services, parameters).
    """

    def __init__(
        self,
        name: str,
        *,
        domain_id: int | None = None,
        subnet: bool = False,
        namespace: str | None = None,
        events: bool = False,
        **node_options: Any,
    ) -> None:
        configure_environment(domain_id, subnet)
        self._rclpy = import_rclpy()
        from rclpy.signals import SignalHandlerOptions

        self.context = self._rclpy.Context()
        self._rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self._spinners: list[tuple[Any, Any]] = []  # (node, executor)
        self._threads: list[threading.Thread] = []
        self._closed = False
        self.faults = FaultLog()  # callbacks that raised despite their guards
        try:
            self.node = self.add_node(name, namespace=namespace, events=events, **node_options)
            self.executor = self._spinners[0][1]
        except BaseException:
            self.context.try_shutdown()
            raise

    def add_node(
        self, name: str, *, namespace: str | None = None, events: bool = False, **options: Any
    ) -> Any:
        """Another node of this context with its own executor (started by :meth:`start`)."""
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor

        node = self._rclpy.create_node(name, context=self.context, namespace=namespace, **options)
        executor = (EventsExecutor if events else SingleThreadedExecutor)(context=self.context)
        executor.add_node(node)
        self._spinners.append((node, executor))
        return node

    def start(self) -> None:
        """Start spinning (callbacks run in the executor threads from now on)."""
        for node, executor in self._spinners[len(self._threads) :]:
            thread = threading.Thread(
                target=self._spin, args=(executor,), name=f"ros-{node.get_name()}", daemon=True
            )
            thread.start()
            self._threads.append(thread)

    def _spin(self, executor: Any) -> None:
        from rclpy.executors import ExternalShutdownException

        while self.context.ok() and not self._closed:
            try:
                executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                return
            except Exception as exc:  # a callback let something out: count it, keep serving
                self.faults.record("ROS executor", exc)
                if self._closed:
                    return
                self.node.get_logger().error(
                    f"a callback failed: {type(exc).__name__}: {exc}", throttle_duration_sec=1.0
                )

    def close(self) -> None:
        """Stop the executors, destroy the nodes and shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for thread in self._threads:
            thread.join(2.0)
        self._threads.clear()
        for node, executor in reversed(self._spinners):
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> RosNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
