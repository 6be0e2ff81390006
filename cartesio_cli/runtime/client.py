"""Clients: the CartesianInterface API over a transport (a running loop, or ROS 2).

``client.get_task("LeftArm").set_pose_reference(pose)`` reads the same whether the
controller runs in this process (:class:`LocalTransport` over a
:class:`~cartesio_cli.runtime.runner.RealtimeRunner`) or in a server on the network
(``cartesio_cli.ros.RosClient``). Calls become :class:`Command`\\ s applied by the control
loop at its next tick; queries read the latest :class:`Snapshot`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Future
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.runtime.commands import Command, pose_to_dict
from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot
from cartesio_cli.stack.registry import Reference


class Transport(Protocol):
    """How a client reaches a controller."""

    def call(self, command: Command, timeout: float) -> Any:
        """Apply a command; return its result or raise :class:`CartesioError`."""
        ...

    def snapshot(self) -> Snapshot:
        """The latest published state."""
        ...

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        """Block until a snapshot of tick >= ``tick`` exists (None on timeout)."""
        ...


class LoopRunner(Protocol):
    """The runner API a :class:`LocalTransport` needs: a :class:`RealtimeRunner` (the loop in
    a thread) or a :class:`~cartesio_cli.realtime.remote.CoreClient` (in a control process)."""

    error: BaseException | None

    @property
    def latest(self) -> Snapshot | None:
        """The newest snapshot."""
        ...

    def submit(self, command: Command) -> Future[Any]:
        """Queue a command; the future completes when the loop applied it."""
        ...

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        """The first snapshot of tick >= ``tick`` (None on timeout)."""
        ...


class LocalTransport:
    """A client of a loop runner (:class:`LoopRunner`): a thread or a control process."""

    def __init__(self, runner: LoopRunner, source: str = "api") -> None:
        self.runner = runner
        self.source = source

    def call(self, command: Command, timeout: float) -> Any:
        if command.source != self.source:
            command = Command(command.method, command.task, command.args, self.source)
        self._check_alive()
        future = self.runner.submit(command)
        try:
            return future.result(timeout)
        except TimeoutError:
            self._check_alive()
            raise CartesioError(
                f"no answer from the control loop within {timeout} s", task=command.task
            ) from None

    def _check_alive(self) -> None:
        """A loop thread that died of an error says so, rather than timing out."""
        error = self.runner.error
        if error is not None:
            raise CartesioError(f"the control loop stopped: {type(error).__name__}: {error}")

    def snapshot(self) -> Snapshot:
        latest = self.runner.latest
        if latest is None:
            raise CartesioError("the control loop has not published any state yet")
        return latest

    def wait_for_tick(self, tick: int, timeout: float) -> Snapshot | None:
        snapshot = self.runner.wait_for_tick(tick, timeout)
        if snapshot is None:
            self._check_alive()
        return snapshot


class TaskProxy:
    """One task of a remote (or threaded) controller: the task API
    (:mod:`~cartesio_cli.interface.task_api`) of every kind, as commands and snapshot reads.

    A method the task's kind does not have is refused by the controller, naming the kind.
    """

    def __init__(self, client: CartesianClient, name: str) -> None:
        self._client = client
        self.name = name

    # ------------------------------------------------------------------ plumbing
    def _call(self, method: str, **args: Any) -> Any:
        return self._client.call(Command(method, self.name, args))

    def _state(self) -> TaskSnapshot:
        return self._client.task_snapshot(self.name)

    @property
    def kind(self) -> str:
        """The task's stack type (Cartesian, Com, Postural, ...)."""
        return self._state().kind

    def _missing(self, what: str) -> CartesioError:
        return CartesioError(f"a {self._state().kind} task has no {what}", task=self.name)

    # ------------------------------------------------------------------ commands
    def set_pose_reference(self, pose: pin.SE3) -> None:
        """Go to ``pose`` (in the base link), jerk-limited."""
        self._call("set_pose_reference", pose=pose_to_dict(pose))

    def set_waypoints(
        self, waypoints: Sequence[tuple[float, pin.SE3]], incremental: bool = False
    ) -> None:
        """Timed poses (seconds from now)."""
        self._call(
            "set_waypoints",
            waypoints=[[float(t), pose_to_dict(p)] for t, p in waypoints],
            incremental=incremental,
        )

    def set_velocity_reference(self, twist: Sequence[float], frame: str | None = None) -> None:
        """Twist ``[v, ω]`` in ``frame`` axes (velocity mode; expires after the TTL)."""
        self._call("set_velocity_reference", twist=[float(x) for x in twist], frame=frame)

    def set_position_reference(self, position: Sequence[float]) -> None:
        """Go to ``position`` (world), jerk-limited (point tasks)."""
        self._call("set_position_reference", position=[float(x) for x in position])

    def set_reference_posture(self, posture: dict[str, float]) -> None:
        """New reference positions for some joints (posture tasks)."""
        self._call("set_reference_posture", posture={k: float(v) for k, v in posture.items()})

    def abort(self) -> None:
        """Brake to rest."""
        self._call("abort")

    def set_base_link(self, base_link: str) -> None:
        """Re-express the task in another link."""
        self._call("set_base_link", base_link=base_link)

    def set_control_mode(self, mode: str) -> None:
        """``position``, ``velocity`` or ``disabled``."""
        self._call("set_control_mode", mode=str(mode))

    def set_active(self, active: bool) -> None:
        """Activate or deactivate the task."""
        self._call("set_active", active=bool(active))

    def set_lambda(self, value: float) -> None:
        """The task gain."""
        self._call("set_lambda", value=float(value))

    def set_weight(self, weight: float | Sequence[float]) -> None:
        """Soft-priority weight."""
        w: Any = float(weight) if np.ndim(weight) == 0 else [float(x) for x in weight]  # type: ignore[arg-type, union-attr]
        self._call("set_weight", weight=w)

    def set_velocity_limits(self, linear: float, angular: float) -> None:
        """Reference velocity limits."""
        self._call("set_velocity_limits", linear=float(linear), angular=float(angular))

    def set_acceleration_limits(self, linear: float, angular: float) -> None:
        """Reference acceleration limits."""
        self._call("set_acceleration_limits", linear=float(linear), angular=float(angular))

    def set_jerk_limits(self, linear: float, angular: float) -> None:
        """Reference jerk limits."""
        self._call("set_jerk_limits", linear=float(linear), angular=float(angular))

    def set_force_reference(self, wrench: Sequence[float]) -> None:
        """The wrench reference, world axes (Interaction, Force)."""
        self._call("set_force_reference", wrench=[float(x) for x in wrench])

    # ------------------------------------------------------------------ queries
    def get_force_reference(self) -> np.ndarray:
        """The force reference at the last published tick (Interaction, Force)."""
        state = self._state()
        if state.force_reference is None:
            raise self._missing("force reference")
        return state.force_reference.copy()

    def get_pose_reference(self) -> tuple[pin.SE3, np.ndarray]:
        """Reference pose and twist."""
        state = self._state()
        if state.reference is None or state.velocity_reference is None:
            raise self._missing("pose reference")
        return state.reference.copy(), state.velocity_reference.copy()

    def get_current_pose(self) -> pin.SE3:
        """The task's pose at the last published tick."""
        state = self._state()
        if state.pose is None:
            raise self._missing("pose")
        return state.pose.copy()  # the caller's to change: snapshots are shared

    def get_distal_link(self) -> str:
        """The controlled link (pose tasks)."""
        state = self._state()
        if not state.distal_link:
            raise self._missing("distal link")
        return state.distal_link

    def get_position_reference(self) -> np.ndarray:
        """The reference position, world (point tasks)."""
        state = self._state()
        if state.reference is None or state.reference_kind is not Reference.POINT:
            raise self._missing("position reference")
        return state.reference.translation.copy()

    def get_current_position(self) -> np.ndarray:
        """The point at the last published tick, world (point tasks)."""
        state = self._state()
        if state.pose is None or state.reference_kind is not Reference.POINT:
            raise self._missing("position")
        return state.pose.translation.copy()

    def get_reference_posture(self) -> dict[str, float]:
        """The reference joint positions (posture tasks)."""
        state = self._state()
        if state.posture_reference is None:
            raise self._missing("posture")
        return dict(state.posture_reference)

    def get_task_state(self) -> str:
        """``online`` or ``reaching``."""
        return self._state().state

    def get_control_mode(self) -> str:
        """The control mode."""
        return self._state().control_mode

    def get_base_link(self) -> str:
        """The base link."""
        return self._state().base_link

    def get_active(self) -> bool:
        """Whether the task is active."""
        return self._state().active

    def get_lambda(self) -> float:
        """The task gain."""
        return self._state().lambda_

    def get_weight(self) -> np.ndarray:
        """Per-row weights."""
        return self._state().weight.copy()

    def get_task_error(self) -> np.ndarray:
        """The task error at the last published tick."""
        return self._state().error.copy()

    def wait_reach(self, timeout: float) -> bool:
        """Wait until the task is ``online`` again; False after ``timeout`` seconds."""
        return self._client.wait_until(lambda s: s.tasks[self.name].state == "online", timeout)


class CartesianClient:
    """The CartesianInterface API over a :class:`Transport`."""

    def __init__(self, transport: Transport, timeout: float = 5.0) -> None:
        self.transport = transport
        self.timeout = timeout
        self._proxies: dict[str, TaskProxy] = {}
        # Wait for snapshots newer than the last applied command — also the commands other
        # clients had applied before this one was made.
        try:
            self._fence = transport.snapshot().tick + 1
        except CartesioError:
            self._fence = -1

    def call(self, command: Command) -> Any:
        """Apply a command and remember the tick after which its effect is visible."""
        result = self.transport.call(command, self.timeout)
        self._fence = self.transport.snapshot().tick + 1
        return result

    def task_snapshot(self, name: str) -> TaskSnapshot:
        """A task's latest state (after the last command took effect)."""
        snapshot = self._fresh_snapshot()
        if name not in snapshot.tasks:
            raise unknown_name_error("task", name, list(snapshot.tasks))
        return snapshot.tasks[name]

    def _fresh_snapshot(self) -> Snapshot:
        if self._fence >= 0:
            fresh = self.transport.wait_for_tick(self._fence, self.timeout)
            if fresh is not None:
                return fresh
        return self.transport.snapshot()

    def get_task(self, name: str) -> TaskProxy:
        """A proxy for the task ``name``."""
        if name not in self._fresh_snapshot().tasks:
            raise unknown_name_error("task", name, self.get_task_list())
        return self._proxies.setdefault(name, TaskProxy(self, name))

    def get_task_list(self) -> list[str]:
        """Every task's name."""
        return list(self._fresh_snapshot().tasks)

    def get_solution(self) -> np.ndarray:
        """The last joint velocities."""
        return self._fresh_snapshot().v.copy()

    def get_state(self) -> Snapshot:
        """The latest snapshot."""
        return self._fresh_snapshot()

    def reset(self) -> None:
        """Every task holds the current state."""
        self.call(Command("reset"))

    def load_controller(self, name: str) -> str:
        """Swap the running controller implementation."""
        return str(self.call(Command("load_controller", None, {"name": name})))

    def set_contact(self, link: str, active: bool) -> None:
        """Release a contact of the acceleration controller (``False``: a foot about to
        lift) or make it one again."""
        self.call(Command("set_contact", None, {"link": link, "active": bool(active)}))

    def add_obstacle(self, shape: dict[str, Any]) -> None:
        """Avoid one more obstacle: ``{name, type, size | radius [, length], pose}``
        (:mod:`cartesio_cli.stack.shapes`)."""
        self.call(Command("add_obstacle", None, {"shape": shape}))

    def update_obstacle(self, name: str, pose: Sequence[float]) -> None:
        """Move a run-time obstacle to ``pose`` (``[x, y, z]``, ``+ rpy`` or ``+ wxyz``)."""
        self.call(Command("update_obstacle", None, {"name": name, "pose": [*map(float, pose)]}))

    def remove_obstacle(self, name: str) -> None:
        """Stop avoiding a run-time obstacle."""
        self.call(Command("remove_obstacle", None, {"name": name}))

    def get_safety(self) -> dict[str, Any]:
        """What the safety rules do, the run-time obstacles and the closest pairs
        (:func:`cartesio_cli.runtime.safety.safety_report`)."""
        return dict(self.transport.call(Command("get_safety"), self.timeout))

    def wait_until(self, condition: Any, timeout: float, interval: float = 0.0) -> bool:
        """Wait until ``condition(snapshot)`` holds (True) or ``timeout`` passes (False).

        The condition is checked on every new snapshot, or at most every ``interval``
        seconds: a client sharing the loop's process then takes less of its time.
        """
        deadline = time.monotonic() + timeout
        snapshot = self._fresh_snapshot()
        while not condition(snapshot):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            if interval > 0:
                time.sleep(min(interval, remaining))
            newer = self.transport.wait_for_tick(snapshot.tick + 1, min(remaining, 0.5))
            snapshot = newer if newer is not None else self.transport.snapshot()
        return True
