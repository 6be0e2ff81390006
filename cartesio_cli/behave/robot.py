"""What a behaviour talks to: one small API over an in-process session or a remote client.

A behaviour never touches the control loop: it gets :class:`Robot` and, through
:meth:`Robot.task`, task objects with the CartesianInterface's per-task methods
(``set_pose_reference``, ``set_waypoints``, ``get_pose_reference``, ``get_current_pose``,
``get_task_state``, ``set_base_link``, ``set_control_mode``, ``set_reference_posture``,
``get_task_error``, ...). In-process those are the controller's task handles and waiting
advances control time tick by tick (offline, as fast as the machine goes); against a running
server they are :class:`~cartesio_cli.runtime.client.TaskProxy` objects and waiting is in
wall-clock time.

Ground truth (a simulated object's pose, contact forces) exists only in-process with a
simulator: :meth:`Robot.simulation` is ``None`` otherwise, and behaviours must cope.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from cartesio_cli.backends.base import simulation_of
from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.runtime.commanding import CommandingHandle
from cartesio_cli.runtime.commands import Command
from cartesio_cli.stack.problem import Problem

__all__ = ["ClientRobot", "InProcessRobot", "Robot", "StackLoader"]

StackLoader = Callable[[Path], Problem]
"""Reads a stack file for :meth:`Robot.load_controller` (default: the stack loader)."""


class Robot(Protocol):
    """The robot as a behaviour sees it."""

    @property
    def time(self) -> float:
        """Control time (s)."""
        ...

    @property
    def controller_name(self) -> str:
        """Name of the running controller implementation."""
        ...

    def task(self, name: str) -> Any:
        """A task by name: a handle in-process, a proxy remotely (same method names)."""
        ...

    def task_names(self) -> list[str]:
        """Every task of the running controller."""
        ...

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``condition()`` holds (True) or ``timeout`` seconds pass (False)."""
        ...

    def load_controller(self, name: str, stack: Path | None = None) -> str:
        """Swap the controller implementation (with its own stack file, if given)."""
        ...

    def joint_positions(self) -> dict[str, float]:
        """Position of every 1-dof joint (of the controller's model)."""
        ...

    def frame_pose(self, frame: str) -> pin.SE3:
        """World pose of a frame of the controller's model (what the IK believes)."""
        ...

    @property
    def simulation(self) -> Any | None:
        """The simulator backend (ground truth) when in-process, else ``None``."""
        ...

    def object_pose(self, name: str) -> pin.SE3:
        """World pose of a scene object: measured in a simulation, else as declared."""
        ...

    def object_size(self, name: str) -> tuple[float, float, float]:
        """Full extent (x, y, z) of a scene object, as declared."""
        ...

    def every_tick(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback`` after every control tick (where ticks are visible); returns a
        function that stops it."""
        ...


class _Scene:
    """Scene objects as declared (robot file and stack ``scene:`` lists)."""

    def __init__(self, entries: list[dict[str, Any]]) -> None:
        self.entries = {str(e.get("name")): e for e in entries}

    def _entry(self, name: str) -> dict[str, Any]:
        if name not in self.entries:
            raise unknown_name_error("scene object", name, list(self.entries))
        return self.entries[name]

    def pose(self, name: str) -> pin.SE3:
        from cartesio_cli.backends.mujoco_scene import SceneObject

        obj = SceneObject.from_dict(self._entry(name))
        w, x, y, z = obj.quat
        return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(obj.pos))

    def size(self, name: str) -> tuple[float, float, float]:
        from cartesio_cli.backends.mujoco_scene import SceneObject

        return SceneObject.from_dict(self._entry(name)).size


class InProcessRobot:
    """A behaviour's view of a :class:`~cartesio_cli.session.Session` run offline.

    Waiting ticks the control loop (and then the session's observers, e.g. video, and the
    :meth:`every_tick` callbacks) until the condition holds; the loop runs as fast as the
    machine allows.
    """

    def __init__(self, session: Any, stack_loader: StackLoader | None = None) -> None:
        self.session = session
        self.loop = session.loop
        self.observers: list[Callable[[], None]] = []
        self.stack_loader = stack_loader
        self.loop.controller.driver = self.tick
        self.scene = _Scene(
            list(session.robot.config.scene) + list(getattr(session.problem, "scene", []))
        )

    def tick(self) -> None:
        """One control period, then the observers and the session's (video) observers."""
        self.loop.tick()
        for observer in self.session.observers:
            observer(self.loop)
        for callback in self.observers:
            callback()

    @property
    def time(self) -> float:
        return float(self.loop.time)

    @property
    def controller_name(self) -> str:
        return str(self.loop.controller.name)

    def task(self, name: str) -> Any:
        # Commands through the loop, so that a recording of the behaviour can be replayed.
        return CommandingHandle(self.loop, self.loop.controller.get_task(name), "behavior")

    def task_names(self) -> list[str]:
        return list(self.loop.controller.get_task_list())

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        if timeout < 0:
            raise CartesioError(f"a timeout must be >= 0 s, got {timeout}")
        end = self.loop.time + timeout
        while not condition():
            if self.loop.time >= end - 1e-9:
                return False
            self.tick()
        return True

    def load_controller(self, name: str, stack: Path | None = None) -> str:
        if stack is not None and self.stack_loader is not None:
            # A custom stack loader: applied directly (such a swap is not replayable).
            controller = self.loop.load_controller(name, self.stack_loader(Path(stack)))
        else:
            args: dict[str, Any] = {"name": name}
            if stack is not None:
                args["stack"] = str(Path(stack).resolve())
            self.loop.execute(Command("load_controller", None, args, "behavior"))
            controller = self.loop.controller
        controller.driver = self.tick
        return str(controller.name)

    def joint_positions(self) -> dict[str, float]:
        robot = self.loop.robot
        robot.update(self.loop.q)
        model = robot.model
        out: dict[str, float] = {}
        for name in robot.joint_names:
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 1:
                out[name] = float(self.loop.q[joint.idx_q])
        return out

    def frame_pose(self, frame: str) -> pin.SE3:
        robot = self.loop.robot
        robot.update(self.loop.q)
        return robot.frame_pose(frame)

    @property
    def simulation(self) -> Any | None:
        return simulation_of(self.session.backend)

    def object_pose(self, name: str) -> pin.SE3:
        sim = self.simulation
        if sim is not None and name in {o.name for o in sim.objects}:
            return sim.body_pose(name)
        return self.scene.pose(name)

    def object_size(self, name: str) -> tuple[float, float, float]:
        return self.scene.size(name)

    def every_tick(self, callback: Callable[[], None]) -> Callable[[], None]:
        self.observers.append(callback)

        def stop() -> None:
            if callback in self.observers:
                self.observers.remove(callback)

        return stop


class ClientRobot:
    """A behaviour's view of a controller behind a :class:`CartesianClient` (threaded or
    remote): commands are queued to the loop, waits are in wall-clock time.

    Wait conditions are checked at most every ``poll_interval`` seconds (5 ms by default), not
    on every tick: a behaviour thread in the loop's process then leaves it the GIL.
    """

    poll_interval = 0.005

    def __init__(self, client: Any, scene: list[dict[str, Any]] | None = None) -> None:
        self.client = client
        self.scene = _Scene(list(scene or []))

    @property
    def time(self) -> float:
        return float(self.client.get_state().time)

    @property
    def controller_name(self) -> str:
        return str(self.client.get_state().controller)

    def task(self, name: str) -> Any:
        return self.client.get_task(name)

    def task_names(self) -> list[str]:
        return list(self.client.get_task_list())

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        return bool(
            self.client.wait_until(lambda _snapshot: condition(), timeout, self.poll_interval)
        )

    def load_controller(self, name: str, stack: Path | None = None) -> str:
        if stack is None:
            return str(self.client.load_controller(name))
        from cartesio_cli.runtime.commands import Command

        # a server whose load_controller takes no stack answers with a clear error
        command = Command("load_controller", None, {"name": name, "stack": str(stack)})
        return str(self.client.call(command))

    def joint_positions(self) -> dict[str, float]:
        state = self.client.get_state()
        postural = [t for t in state.tasks.values() if t.posture_reference is not None and t.active]
        if not postural:
            raise CartesioError("joint positions over a client need a Postural task")
        task = postural[0]
        reference = task.posture_reference or {}
        # the postural error is reference ⊖ q, one row per joint in the reference's order
        if len(task.error) != len(reference):
            return dict(reference)
        return {
            j: ref - float(err) for (j, ref), err in zip(reference.items(), task.error, strict=True)
        }

    def frame_pose(self, frame: str) -> pin.SE3:
        state = self.client.get_state()
        if frame in state.frames:
            return state.frames[frame]
        for task in state.tasks.values():
            if task.distal_link == frame and task.base_link == "world" and task.pose is not None:
                return task.pose
        raise CartesioError(f"frame '{frame}' is not published by the server")

    @property
    def simulation(self) -> Any | None:
        return None

    def object_pose(self, name: str) -> pin.SE3:
        return self.scene.pose(name)

    def object_size(self, name: str) -> tuple[float, float, float]:
        return self.scene.size(name)

    def every_tick(self, callback: Callable[[], None]) -> Callable[[], None]:
        return lambda: None  # ticks happen in the server: nothing to observe here
