"""``--web``: serve the robot in 3-D with markers and sliders (viser), on localhost by default.

The page is one more client of the controller: it reads snapshots and sends commands
through a :class:`~cartesio_cli.runtime.client.CartesianClient` (source ``web``), like the
REPL. A refresher thread poses the robot and the markers from the latest snapshot.
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import sys
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cartesio_cli.cli_options import DEFAULT_WEB_HOST, DEFAULT_WEB_PORT
from cartesio_cli.client.connection import Link
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.stack.registry import Reference
from cartesio_cli.viz.kinematics import FrameKinematics
from cartesio_cli.viz.markers import TaskMarker
from cartesio_cli.viz.panels import PosturalPanel, StatusPanel, TaskPanel
from cartesio_cli.viz.robot_view import RobotView
from cartesio_cli.viz.safety_view import SafetyView
from cartesio_cli.viz.sender import Sender

REFRESH_PERIOD = 1.0 / 20.0  # s


def is_loopback(host: str) -> bool:
    """Whether ``host`` only serves this machine (``localhost``, 127.0.0.0/8, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class WebHandle:
    """A running page: its URL, and how to stop it (and the runner it started, if any)."""

    server: Any
    host: str
    port: int
    client: Any
    runner: RealtimeRunner | None = None
    page: Page | None = None
    _stop: threading.Event = field(default_factory=threading.Event)
    _closers: list[Any] = field(default_factory=list)

    @property
    def url(self) -> str:
        """Where to point a browser."""
        host = "localhost" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}"

    def wait(self, duration: float | None = None) -> None:
        """Block for ``duration`` seconds (forever with None) or until Ctrl-C / :meth:`close`."""
        with contextlib.suppress(KeyboardInterrupt):
            self._stop.wait(duration)

    def close(self) -> None:
        """Stop the page (safe to call twice)."""
        self._stop.set()
        while self._closers:
            self._closers.pop()()


def _no_share_url(*args: Any, **kwargs: Any) -> None:
    """Replaces viser's share-URL request, which would open a public tunnel."""
    return None


def _resolve_target(target: Any, robot: RobotModel | None) -> tuple[Any, RobotModel | None, Any]:
    """(client, robot model, runner to stop or None) for whatever ``start_web`` was given."""
    from cartesio_cli.session import Session

    if isinstance(target, Session):
        runner = RealtimeRunner(target.loop)
        runner.start()
        return CartesianClient(LocalTransport(runner, source="web")), target.robot, runner
    if isinstance(target, RealtimeRunner):
        client = CartesianClient(LocalTransport(target, source="web"))
        return client, robot or target.loop.robot, None
    if isinstance(target, Link):
        return target.client("web"), robot or target.robot, None
    return target, robot or getattr(target, "robot", None), None


def start_web(
    target: Any,
    host: str = DEFAULT_WEB_HOST,
    port: int = DEFAULT_WEB_PORT,
    robot: RobotModel | None = None,
    fancy_lighting: bool = False,
) -> WebHandle:
    """Serve the page for ``target`` and return at once.

    ``target`` is a :class:`~cartesio_cli.session.Session` (its loop then runs in a new
    :class:`RealtimeRunner`, stopped by :meth:`WebHandle.close`), a running runner, a
    :class:`~cartesio_cli.client.connection.Link`, or any client with the CartesianClient API
    (then pass ``robot`` to see the robot; without it only markers are shown, in base-link
    coordinates). ``host`` defaults to 127.0.0.1: other machines cannot connect unless a
    non-loopback address (such as 0.0.0.0) is given. ``port`` 0 picks a free port; a busy
    port moves to the next free one (see :attr:`WebHandle.url`). ``fancy_lighting`` adds
    an environment map and shadows: nicer on a GPU, but ~100x slower in a software renderer.
    """
    try:
        import viser
    except ImportError as exc:
        raise CartesioError(f"--web needs viser (pip install viser yourdfpy): {exc}") from None
    client, model, runner = _resolve_target(target, robot)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner regardless
            server = viser.ViserServer(host=host, port=port, verbose=False)
    except OSError as exc:
        if runner is not None:
            runner.stop()
        raise CartesioError(f"cannot serve the web page on {host}:{port}: {exc}") from None
    # No public share tunnel: the page is served on `host` and nowhere else.
    server.request_share_url = _no_share_url  # type: ignore[method-assign]
    server.gui.configure_theme(show_share_button=False, control_width="medium")
    if not is_loopback(host):
        print(
            f"warning: the web page listens on {host}:{server.get_port()}: anyone who can "
            "reach this machine can move the robot (no authentication)",
            file=sys.stderr,
        )
    handle = WebHandle(server, host, server.get_port(), client, runner)
    if runner is not None:
        handle._closers.append(runner.stop)
    handle._closers.append(server.stop)
    try:
        page = Page(server, client, model, fancy_lighting)
    except BaseException:
        handle.close()
        raise
    handle.page = page
    handle._closers.append(page.close)
    return handle


class Page:
    """The scene and panel of one server, kept in step with the controller."""

    def __init__(
        self, server: Any, client: Any, robot: RobotModel | None, fancy_lighting: bool = False
    ) -> None:
        self.server = server
        self.client = client
        if not fancy_lighting:
            server.scene.configure_environment_map(None)
            server.scene.configure_default_lights(True, cast_shadow=False)
        self.status = StatusPanel(server)
        self.sender = Sender(self.status.notify)
        snapshot = client.get_state()
        self.kinematics = FrameKinematics(robot) if robot is not None else None
        self.view: RobotView | None = None
        server.scene.set_up_direction("+z")
        if robot is not None and self.kinematics is not None:
            self.kinematics.update(snapshot.q)
            self.view = RobotView(server, robot, self.kinematics)
            self.view.show(snapshot.q)
            self._place_camera(self.kinematics)
        server.scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1)
        self.marker_scale = 0.25 * (self.kinematics.extent() if self.kinematics else 0.5)
        self.markers: dict[str, TaskMarker] = {}
        self.panels: dict[str, TaskPanel] = {}
        self.postural: dict[str, PosturalPanel] = {}
        self.safety = SafetyView(server, client)
        self._build(snapshot)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cartesio-web", daemon=True)
        self._thread.start()

    def _place_camera(self, kinematics: FrameKinematics) -> None:
        centre, size = kinematics.centre(), kinematics.extent()
        camera = self.server.initial_camera
        camera.look_at = tuple(float(v) for v in centre)
        camera.position = tuple(float(v) for v in centre + np.array([1.6, 1.2, 0.8]) * size)
        camera.up = (0.0, 0.0, 1.0)

    def _build(self, snapshot: Any) -> None:
        kinematics = self.kinematics or _NoKinematics()
        links = kinematics.links() if self.kinematics is not None else ["world"]
        for task in snapshot.tasks.values():
            expand = len(self.panels) < 2  # a long stack: open the first two, fold the rest
            if task.reference_kind.moves_in_space and task.reference is not None:
                marker = TaskMarker(
                    self.server,
                    task.name,
                    task.kind,
                    self.client,
                    self.sender,
                    kinematics,  # type: ignore[arg-type]
                    self.marker_scale,
                )
                self.markers[task.name] = marker
                marker.sync(task, force=True)
                self.panels[task.name] = TaskPanel(
                    self.server,
                    task,
                    marker,
                    self.client,
                    self.sender,
                    links,
                    self.status.notify,
                    expand,
                )
            elif task.reference_kind is Reference.POSTURE and self.kinematics is not None:
                self.postural[task.name] = PosturalPanel(
                    self.server, task, self.client, self.sender, self.kinematics, expand
                )

    def refresh(self) -> None:
        """Pose the robot, markers and controls from the latest snapshot."""
        snapshot = self.client.get_state()
        if self.kinematics is not None:
            self.kinematics.update(snapshot.q)
        if self.view is not None:
            self.view.show(snapshot.q)
        for name, task in snapshot.tasks.items():
            if name in self.markers:
                self.markers[name].sync(task)
                self.panels[name].sync(task)
            elif name in self.postural:
                self.postural[name].sync(task)
        if hasattr(self.client, "get_safety"):
            self.safety.refresh()
        self.status.sync(snapshot, self.safety.status)

    def _run(self) -> None:
        while not self._stop.wait(REFRESH_PERIOD):
            try:
                self.refresh()
            except CartesioError as exc:
                self.status.notify(exc.format())
            except Exception as exc:  # keep the page alive; say what broke
                self.status.notify(f"internal error: {type(exc).__name__}: {exc}")

    def close(self) -> None:
        """Stop refreshing and sending."""
        self._stop.set()
        self._thread.join(2.0)
        self.sender.close()


class _NoKinematics:
    """Stand-in without a robot model: every base link is taken as the world."""

    robot = None

    def world(self, frame: str) -> Any:
        import pinocchio as pin

        return pin.SE3.Identity()

    def links(self) -> list[str]:
        return ["world"]

    def extent(self) -> float:
        return 0.5
