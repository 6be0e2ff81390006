"""The output side: snapshots from the control loop become ROS 2 messages, in their own thread.

Rates are in ticks of the control loop: ``solution`` at ``publish_rate`` (default every tick),
``/tf``, ``state`` and the per-task topics at their own lower rates, ``heartbeat`` (timing
statistics) a few times a second. ``/tf_static`` is published once, latched (transient
local), so late subscribers get it. A thread that sleeps on the snapshot queue costs less
than rclpy timers, and keeps message building out of both the loop and the executor.

From a control process (a :class:`SolutionSource`) the solution is published by the client's
reader thread the moment its row arrives, from the row itself, and this thread receives only
the snapshots of the ticks a slower topic is due at: a hand-off per tick to a second thread
was the largest share of a reference's way to its solution. From a threaded runner the
thread publishes the solution as well (the loop thread must not).
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from cartesio_msgs.msg import Heartbeat, State, TaskError
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from cartesio_cli.realtime.remote import SOLUTION_CATCH_UP
from cartesio_cli.robot.description import viewer_urdf
from cartesio_cli.ros import names
from cartesio_cli.ros.bridge import LoopBridge
from cartesio_cli.ros.conversions import (
    JointLayout,
    doubles,
    point_msg,
    pose_msg,
    posture_msg,
    stamp_now,
    state_msg,
    twist_msg,
)
from cartesio_cli.ros.obstacles import ObstacleTopic, SafetyPoller, collision_markers
from cartesio_cli.ros.tf import TfTree
from cartesio_cli.runtime.snapshot import Snapshot
from cartesio_cli.stack.registry import Reference
from cartesio_cli.validation import safe_text

STATIC_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
TF_QOS = QoSProfile(depth=100)
DEPTH = 10
#: Most snapshots whose solution is still published when the publisher is behind (each costs
#: a few tens of µs: a longer backlog would only delay the newest): the client's own rule.
CATCH_UP = SOLUTION_CATCH_UP


#: The slowest the non-solution snapshots arrive (Hz): twice the safety report's 10 Hz (so
#: that it never waits a whole extra period) and at least twice the heartbeat's rate.
FLOOR_RATE = 20.0


@runtime_checkable
class SolutionSource(Protocol):
    """A runner that hands each tick's joint solution to a callback as soon as it has it
    (:class:`~cartesio_cli.realtime.remote.CoreClient`)."""

    def add_solution_sink(self, sink: Any) -> None:
        """Call ``sink(tick, q, v)`` for every tick."""
        ...

    def remove_solution_sink(self, sink: Any) -> None:
        """Stop calling ``sink``."""
        ...


@dataclass(frozen=True)
class Rates:
    """Publication rates (Hz); ``None`` for ``solution`` means every control tick."""

    solution: float | None = None
    tf: float = 100.0
    state: float = 100.0
    tasks: float = 100.0
    heartbeat: float = 2.0


class _Every:
    """True once per period of ``rate`` Hz, counted in control ticks.

    ``phase`` (a fraction of the period) staggers the slower topics, so that each tick's
    idle time absorbs at most one of them instead of all landing on the same tick (where
    their Python work would hold the GIL while the next tick computes).
    """

    def __init__(self, rate: float | None, dt: float, phase: float = 0.0) -> None:
        self.period = 1 if rate is None else max(1, round(1.0 / (rate * dt)))
        self.offset = int(phase * self.period) % self.period
        self._last: int | None = None

    def hits(self, tick: int) -> bool:
        """Whether ``tick`` starts a period (no state: any thread may ask)."""
        return (tick - self.offset) % self.period == 0

    def due(self, tick: int) -> bool:
        """Whether the topic is due at ``tick``: once per period, even if its first tick
        was skipped."""
        slot = (tick - self.offset) // self.period
        if slot == self._last:
            return False
        self._last = slot
        return True


class SnapshotPublisher:
    """Publishes every output topic from the runner's snapshots (one thread)."""

    def __init__(self, node: Any, bridge: LoopBridge, rates: Rates, tree: TfTree) -> None:
        self.node = node
        self.bridge = bridge
        self.rates = rates
        self.tree = tree
        runner: Any = bridge.runner  # a RealtimeRunner or a CoreClient
        dt = runner.loop.dt
        self.layout = JointLayout.of(runner.loop.robot)
        self._solution_every = _Every(rates.solution, dt)
        self._tf_every = _Every(rates.tf, dt, 0.2)
        self._state_every = _Every(rates.state, dt, 0.5)
        self._tasks_every = _Every(rates.tasks, dt, 0.8)
        self._slower = (
            self._tf_every,
            self._state_every,
            self._tasks_every,
            _Every(max(FLOOR_RATE, 2 * rates.heartbeat), dt),
        )
        # a control process's client: the solution goes out from its reader thread
        self._solutions: SolutionSource | None = (
            runner if isinstance(runner, SolutionSource) else None
        )
        if self.direct:
            self._queue = runner.subscribe(maxsize=256, wants=self._slower_topic_due)
        else:
            self._queue = runner.subscribe(maxsize=256)
        self._heartbeat_period = 1.0 / rates.heartbeat
        self._next_heartbeat = 0.0
        self.published = 0
        self.skipped = 0  # snapshots with only their solution published (a newer one waited)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._solution_msg = JointState()
        self._solution_msg.name = list(self.layout.names)

        create = node.create_publisher
        self.solution = create(JointState, names.SOLUTION, DEPTH)
        self.state = create(State, names.STATE, DEPTH)
        self.com = create(PointStamped, names.COM_POSITION, DEPTH)
        self.heartbeat = create(Heartbeat, names.HEARTBEAT, DEPTH)
        self.errors = create(String, names.ERRORS, 100)
        self.tf = create(TFMessage, names.TF, TF_QOS)
        self.tf_static = create(TFMessage, names.TF_STATIC, STATIC_QOS)
        self.description = create(String, names.ROBOT_DESCRIPTION, STATIC_QOS)
        self.collision_markers = create(MarkerArray, names.COLLISION_MARKERS, DEPTH)
        self.safety = SafetyPoller(bridge)
        self.obstacles = ObstacleTopic(node, bridge)
        self.task_topics: dict[str, dict[str, Any]] = {}
        for task in bridge.latest.tasks.values():
            topic = lambda leaf, t=task.name: names.task_topic(t, leaf)  # noqa: E731
            pubs: dict[str, Any] = {"error": create(TaskError, topic(names.TASK_ERROR), DEPTH)}
            reference = task.reference_kind
            if reference.takes_pose:
                pubs["reference"] = create(PoseStamped, topic(names.CURRENT_REFERENCE), DEPTH)
                pubs["velocity"] = create(
                    TwistStamped, topic(names.CURRENT_VELOCITY_REFERENCE), DEPTH
                )
            elif reference is Reference.POINT:
                pubs["reference"] = create(PointStamped, topic(names.CURRENT_REFERENCE), DEPTH)
            elif reference is Reference.POSTURE:
                pubs["reference"] = create(JointState, topic(names.CURRENT_REFERENCE), DEPTH)
            self.task_topics[task.name] = pubs

    # ------------------------------------------------------------------ thread
    def start(self) -> None:
        """Publish /tf_static and /robot_description (latched), then start publishing."""
        latest = self.bridge.latest
        self.tf_static.publish(self.tree.static_message(latest.q, stamp_now()))
        self.description.publish(
            String(data=viewer_urdf(self.bridge.runner.loop.robot.config.urdf))
        )
        self._thread = threading.Thread(target=self._run, name="ros-publisher", daemon=True)
        self._thread.start()
        if self._solutions is not None:
            self._solutions.add_solution_sink(self._on_solution)

    def stop(self) -> None:
        """Stop the thread (and stop receiving snapshots and solutions)."""
        self._stop.set()
        if self._solutions is not None:
            self._solutions.remove_solution_sink(self._on_solution)
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self.bridge.runner.unsubscribe(self._queue)

    @property
    def direct(self) -> bool:
        """Whether the solution is published from the client's reader thread, not here."""
        return self._solutions is not None

    def _slower_topic_due(self, tick: int) -> bool:
        return any(every.hits(tick) for every in self._slower)

    def _on_solution(self, tick: int, q: np.ndarray, v: np.ndarray) -> None:
        """A tick's solution, on the control-process client's reader thread."""
        try:
            self._publish_joints(tick, q, v, stamp_now())
        except Exception as exc:  # never let one bad message end the reader thread
            if not self._stop.is_set():
                self.node.get_logger().error(
                    f"publishing the solution failed: {type(exc).__name__}: {exc}",
                    throttle_duration_sec=1.0,
                )

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                snapshot = self._queue.get(timeout=0.1)
            except queue.Empty:
                self._drain_errors()
                continue
            waiting = [snapshot]
            while True:
                try:
                    waiting.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            # Behind: the solutions of the last few ticks (cheap), the other topics for the
            # newest snapshot only; further behind, fresh beats complete (the bag has all).
            self.skipped += len(waiting) - 1
            try:
                if not self.direct:
                    for older in waiting[-CATCH_UP:-1]:
                        self._publish_solution(older, stamp_now())
                self.publish(waiting[-1])
            except Exception as exc:  # never let one bad message end the output thread
                if self._stop.is_set():
                    return
                self.node.get_logger().error(f"publishing failed: {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ messages
    def publish(self, snapshot: Snapshot) -> None:
        """Publish what is due at this snapshot's tick."""
        tick = snapshot.tick
        stamp = stamp_now()
        if not self.direct:
            self._publish_solution(snapshot, stamp)
        if self._tf_every.due(tick):
            self.tf.publish(self.tree.moving_message(snapshot.q, stamp))
        if self._state_every.due(tick) and self.state.get_subscription_count() > 0:
            self.state.publish(state_msg(snapshot, stamp))
        if self._tasks_every.due(tick):
            self._publish_tasks(snapshot, stamp)
        now = time.monotonic()
        if self.safety.poll(now):
            self._publish_safety(stamp)
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self._heartbeat_period
            self.heartbeat.publish(self._heartbeat(snapshot, stamp))
            self._drain_errors()

    def _publish_solution(self, snapshot: Snapshot, stamp: Any) -> None:
        self._publish_joints(snapshot.tick, snapshot.q, snapshot.v, stamp)

    def _publish_joints(self, tick: int, q: np.ndarray, v: np.ndarray, stamp: Any) -> None:
        if self._solution_every.due(tick):
            msg = self._solution_msg
            msg.header.stamp = stamp
            msg.position = doubles(self.layout.positions(q))
            msg.velocity = doubles(self.layout.velocities(v))
            self.solution.publish(msg)
            self.published += 1

    def _publish_safety(self, stamp: Any) -> None:
        report = self.safety.latest
        self.obstacles.sync(report.get("obstacles", []))
        if self.collision_markers.get_subscription_count() > 0:
            self.collision_markers.publish(collision_markers(report, stamp))

    def _publish_tasks(self, snapshot: Snapshot, stamp: Any) -> None:
        world = names.tf_frame(names.WORLD_FRAME)
        com = PointStamped(point=point_msg(snapshot.com))
        com.header.stamp, com.header.frame_id = stamp, world
        self.com.publish(com)
        for name, pubs in self.task_topics.items():
            task = snapshot.tasks.get(name)
            if task is None:
                continue
            error = TaskError(error=doubles(task.error), norm=float(_norm(task.error)))
            error.header.stamp = stamp
            pubs["error"].publish(error)
            reference = pubs.get("reference")
            if reference is None:
                continue
            frame = names.tf_frame(task.base_link)
            if task.reference_kind.takes_pose and task.reference is not None:
                pose = PoseStamped(pose=pose_msg(task.reference))
                pose.header.stamp, pose.header.frame_id = stamp, frame
                reference.publish(pose)
                if task.velocity_reference is not None:
                    twist = TwistStamped(twist=twist_msg(task.velocity_reference))
                    twist.header.stamp, twist.header.frame_id = stamp, frame
                    pubs["velocity"].publish(twist)
            elif task.reference_kind is Reference.POINT and task.reference is not None:
                point = PointStamped(point=point_msg(task.reference.translation))
                point.header.stamp, point.header.frame_id = stamp, world
                reference.publish(point)
            elif task.posture_reference is not None:
                reference.publish(posture_msg(task.posture_reference, stamp))

    def _heartbeat(self, snapshot: Snapshot, stamp: Any) -> Heartbeat:
        runner = self.bridge.runner
        timing = runner.timing.summary()  # ring buffers: safe from this thread
        stats = runner.loop.stats
        msg = Heartbeat(
            tick=int(snapshot.tick),
            time=float(snapshot.time),
            controller=snapshot.controller,
            solver_status=snapshot.solver_status,
            rate=1.0 / runner.loop.dt,
            period_mean=timing.period_mean,
            period_max=timing.period_max,
            jitter_rms=timing.jitter_rms,
            jitter_p99=timing.jitter_p99,
            compute_p50=timing.compute_p50,
            compute_p99=timing.compute_p99,
            compute_max=timing.compute_max,
            overruns=int(timing.overruns),
            dropped_snapshots=int(runner.dropped),
            rejected_commands=int(self.bridge.rejected),
            position_limit_violations=int(stats.position_violations),
            velocity_limit_violations=int(stats.velocity_violations),
            faults=int(runner.loop.faults.count),
            last_fault=safe_text(runner.loop.faults.last),
            safety=[safe_text(line) for line in self.safety.latest.get("status", [])],
        )
        msg.header.stamp = stamp
        return msg

    def _drain_errors(self) -> None:
        logger = self.node.get_logger()
        for _ in range(100):
            try:
                message = self.bridge.errors.get_nowait()
            except queue.Empty:
                return
            self.errors.publish(String(data=message))
            logger.warning(f"rejected: {message}", throttle_duration_sec=1.0)


def _norm(values: Any) -> float:
    return float(np.linalg.norm(values))
