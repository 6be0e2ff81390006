"""Where a behaviour runs: an in-process session built from its stack, or a remote server."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from cartesio_cli.behave.machine import Behaviour
from cartesio_cli.behave.robot import ClientRobot, InProcessRobot
from cartesio_cli.errors import CartesioError
from cartesio_cli.session import Session

__all__ = ["behaviour_stack", "connect", "open_realtime", "open_session"]


def behaviour_stack(cls: type[Behaviour], path: Path) -> Path:
    """The stack file a behaviour declares (``stack = ...``, relative to its file)."""
    if not cls.stack:
        raise CartesioError(
            f"{cls.__name__} declares no stack: set stack = '<stack file>' in the class",
            file=path,
        )
    stack = (path.parent / cls.stack).resolve()
    if not stack.exists():
        raise CartesioError(f"stack file '{cls.stack}' not found (looked at {stack})", file=path)
    return stack


def open_session(
    cls: type[Behaviour],
    path: Path,
    backend: str = "mujoco",
    rate: float | None = None,
    video: Path | None = None,
) -> tuple[Session, InProcessRobot]:
    """Build the behaviour's session (its stack, on ``backend``) and the robot it sees."""
    session = Session.build(behaviour_stack(cls, path), rate=rate or cls.rate, backend=backend)
    session.loop.schedule = None  # the stack's `targets:` are for `cartesio run`, not here
    if video is not None:
        from cartesio_cli.parts import Video

        session.attach(Video(video))
    return session, InProcessRobot(session)


def open_realtime(
    cls: type[Behaviour],
    path: Path,
    backend: str = "mujoco",
    rate: float | None = None,
    record: Path | None = None,
    rt_cpu: int | None = None,
    rt_priority: int | None = None,
) -> tuple[Any, Any, ClientRobot]:
    """The behaviour's stack in a control process of its own, at wall-clock rate, and the
    client robot that drives it from this process: (control process, its client, robot).

    The control process records the run (``record``); its snapshots carry the task links'
    poses (the behaviour reads them with ``frame_pose``); ``rt_cpu``/``rt_priority`` are its
    real-time settings.
    """
    from cartesio_cli.realtime.launch import CoreOptions, CoreProcess
    from cartesio_cli.realtime.remote import CoreClient
    from cartesio_cli.runtime.client import CartesianClient, LocalTransport
    from cartesio_cli.stack.loader import load_problem

    stack = behaviour_stack(cls, path)
    options = CoreOptions(
        stack, None, rate or cls.rate, backend, record=record, task_frames=True,
        rt_cpu=rt_cpu, rt_priority=rt_priority,
    )  # fmt: skip
    core = CoreProcess(options).start()
    try:
        remote = CoreClient(core.name, "behaviour")
    except BaseException:
        core.stop()
        raise
    client = CartesianClient(LocalTransport(remote, source="behaviour"))
    return core, remote, ClientRobot(client, load_problem(stack).scene)


def connect(scene: list[dict[str, Any]] | None = None) -> ClientRobot:
    """A robot behind a running ``cartesio run --ros`` server (needs the ROS 2 client).

    ``scene`` lists the objects the behaviour may ask about (their declared poses).
    """
    try:
        ros: Any = importlib.import_module("cartesio_cli.ros")
        client_class = ros.RosClient
    except (ImportError, AttributeError) as exc:
        raise CartesioError(
            f"--connect needs the ROS 2 client (cartesio_cli.ros.RosClient): {exc}"
        ) from None
    try:
        client = client_class()
    except CartesioError:
        raise
    except Exception as exc:
        raise CartesioError(f"cannot connect to the controller: {exc}") from None
    return ClientRobot(client, scene)
