"""Where the interactive tools get a controller: a local runner, or a server (``--connect``).

Every face (the REPL, the web page, keyboard teleoperation) talks to the controller only
through a client with the :class:`~cartesio_cli.runtime.client.CartesianClient` API. A
:class:`Link` hands out such clients, one per face (each tagged with its ``source``, so the
recorder can tell who sent what), and owns what must be stopped at the end.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cartesio_cli import cli_options
from cartesio_cli.errors import CartesioError

if TYPE_CHECKING:
    from cartesio_cli.robot.model import RobotModel
    from cartesio_cli.robot.source import RobotSource
    from cartesio_cli.runtime.client import CartesianClient
    from cartesio_cli.runtime.runner import RealtimeRunner

# A client factory: source tag ("repl", "web", "teleop") -> a client with the CartesianClient API.
ClientFactory = Callable[[str], Any]


class Link:
    """A controller the tools can talk to, and how to let go of it."""

    def __init__(
        self,
        factory: ClientFactory,
        description: str,
        robot: RobotModel | None = None,
        runner: Any = None,
        closers: list[Callable[[], Any]] | None = None,
    ) -> None:
        self._factory = factory
        self.description = description
        self.robot = robot
        self.runner = runner  # the loop's runner API (timing, status): a thread or a process
        self._closers = list(closers or [])

    def client(self, source: str) -> Any:
        """A new client whose commands are tagged with ``source``."""
        return self._factory(source)

    def on_close(self, closer: Callable[[], Any]) -> None:
        """Run ``closer`` when the link closes (last registered, first run)."""
        self._closers.append(closer)

    def close(self) -> None:
        """Stop what the link started (safe to call twice)."""
        while self._closers:
            self._closers.pop()()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def local_link(
    stack: str | Path,
    robot: RobotSource | None = None,
    rate: float = 1000.0,
    backend: str = "kinematic",
    play_targets: bool = False,
) -> Link:
    """Start the stack's controller in a control process of its own (it ends with this one)
    and link to it through shared memory (see ``docs/runtime.md``).

    The stack's ``targets:`` (a scripted demo) are skipped unless ``play_targets``: an
    interactive session starts with the robot holding still.
    """
    from cartesio_cli.realtime.launch import CoreOptions, CoreProcess

    options = CoreOptions(Path(stack), None, rate, backend, robot=robot, play_targets=play_targets)
    core = CoreProcess(options).start()
    try:
        link = core_link(core.name, f"{Path(stack).name} ({backend}, control process {core.pid})")
    except BaseException:
        core.stop()
        raise
    link.on_close(core.stop)
    return link


def core_link(name: str, description: str | None = None) -> Link:
    """A link to the running control process ``name``: one shared connection, each face's
    client tagging its commands with its ``source``."""
    from cartesio_cli.realtime.remote import CoreClient
    from cartesio_cli.runtime.client import CartesianClient, LocalTransport

    remote = CoreClient(name, "link")  # fails now, clearly, if there is no such process

    def factory(source: str) -> CartesianClient:
        return CartesianClient(LocalTransport(remote, source=source))

    return Link(
        factory, description or f"control process {name}", remote.loop.robot, remote, [remote.close]
    )


def runner_link(runner: RealtimeRunner, description: str = "local controller") -> Link:
    """A link to a runner in this process (started now if it is not running)."""
    started = not runner.running
    if started:
        runner.start()

    from cartesio_cli.runtime.client import CartesianClient, LocalTransport

    def factory(source: str) -> CartesianClient:
        return CartesianClient(LocalTransport(runner, source=source))

    closers: list[Callable[[], Any]] = [runner.stop] if started else []
    return Link(factory, description, runner.loop.robot, runner, closers)


def remote_link(domain_id: int | None = None, factory: ClientFactory | None = None) -> Link:
    """A link to a controller served over ROS 2 (``cartesio_cli.ros.client.RosClient``).

    ``domain_id`` is the server's ROS_DOMAIN_ID (default: the environment's); ``factory``
    replaces the ROS client (tests, other middlewares).
    """
    if factory is not None:
        return Link(factory, "remote controller")
    clients = RosClients(domain_id)
    where = "" if domain_id is None else f" on ROS_DOMAIN_ID={domain_id}"
    return Link(clients, f"ROS 2 server{where}", closers=[clients.close])


class RosClients:
    """Makes the ROS 2 client on first use (one per process: every face shares it)."""

    def __init__(self, domain_id: int | None = None) -> None:
        try:
            from cartesio_cli.ros.client import RosClient
        except ImportError as exc:
            raise CartesioError(
                "--connect needs the ROS 2 client (cartesio_cli.ros.client.RosClient), which "
                f"is not available in this installation ({exc}); run the controller locally "
                "with a stack file instead"
            ) from None
        self._cls = RosClient
        self._params = inspect.signature(RosClient).parameters
        self.domain_id = domain_id
        self.client: Any = None

    def __call__(self, source: str) -> Any:
        if self.client is None:
            kwargs: dict[str, Any] = {}
            if self.domain_id is not None and "domain_id" in self._params:
                kwargs["domain_id"] = self.domain_id
            self.client = self._cls(**kwargs)
        return self.client

    def close(self) -> None:
        """Leave the ROS graph."""
        if self.client is not None and hasattr(self.client, "close"):
            self.client.close()
        self.client = None


def open_link(
    stack: Path | None,
    connect: bool,
    domain_id: int | None = None,
    robot: RobotSource | None = None,
    rate: float = 1000.0,
    backend: str = "kinematic",
    play_targets: bool = False,
    factory: ClientFactory | None = None,
) -> Link:
    """A local link for ``stack``, or a remote one with ``connect`` (exactly one of them).

    ``robot``: by default the stack's ``robot:``.
    """
    if connect and stack is not None:
        raise CartesioError("give either a stack file or --connect, not both")
    if connect:
        return remote_link(domain_id, factory)
    if stack is None:
        raise CartesioError("give a stack file to run locally, or --connect to use a server")
    return local_link(stack, robot, rate, backend, play_targets)


@dataclass(frozen=True)
class LinkOptions:
    """A command line's choice of controller: a stack run here, or ``--connect`` to a server."""

    stack: Path | None = None
    connect: bool = False
    domain_id: int | None = None
    rate: float = 1000.0
    backend: str = "kinematic"
    play_targets: bool = False
    robot: RobotSource | None = None

    def open(self, factory: ClientFactory | None = None) -> Link:
        """The link (``factory`` builds the ``--connect`` clients; default: ROS 2)."""
        return open_link(
            self.stack,
            self.connect,
            self.domain_id,
            self.robot,
            self.rate,
            self.backend,
            self.play_targets,
            factory,
        )


def _link_options(**given: Any) -> LinkOptions:
    robot = {name: given.pop(name) for name, _, _ in cli_options.ROBOT_OPTIONS}
    return LinkOptions(**given, robot=cli_options.robot_source(**robot))


def link_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Give a command the options choosing its controller (the stack, ``--connect``,
    ``--domain-id``, ``--rate``, ``--backend``, ``--play-targets`` and the robot options),
    defined once; it receives them as one ``link: LinkOptions`` parameter."""
    types = {
        "stack": cli_options.LocalStackArg,
        "connect": cli_options.ConnectOpt,
        "domain_id": cli_options.DomainOpt,
        "rate": cli_options.RateOpt,
        "backend": cli_options.BackendOpt,
        "play_targets": cli_options.PlayTargetsOpt,
    }
    defaults = {f.name: f.default for f in fields(LinkOptions)}
    options = (
        *((name, hint, defaults[name]) for name, hint in types.items()),
        *cli_options.ROBOT_OPTIONS,
    )
    group = cli_options.option_group(options, "link", _link_options, LinkOptions=LinkOptions)
    return group(command)
