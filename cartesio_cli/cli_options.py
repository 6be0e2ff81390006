"""Every command-line option of the ``cartesio`` programs, defined once, with its validator.

A bad value is refused while the command line is parsed, naming the option and the rule
(``Invalid value for '--rate': expected a finite number > 0, got nan``), before any work
starts. Commands import the ``...Opt`` annotations from here instead of writing their own.
"""

from __future__ import annotations

import functools
import inspect
import math
import os
import re
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cartesio_cli.errors import CartesioError

if TYPE_CHECKING:
    from cartesio_cli.robot.source import RobotSource

BACKENDS = ("kinematic", "mujoco")
BAG_STORAGES = ("mcap", "sqlite3")
#: ROS 2 domain ids that map to valid DDS ports (0..232; 0..101 are safe everywhere).
MAX_DOMAIN_ID = 232
DEFAULT_WEB_HOST = "127.0.0.1"
DEFAULT_WEB_PORT = 8080
#: Longest control run or wait a command accepts (a day), so a typo cannot mean "forever".
MAX_SECONDS = 86_400.0
#: Fastest control loop accepted (Hz): beyond it a period is below a microsecond.
MAX_RATE = 1e6
_HOST = re.compile(r"^[A-Za-z0-9.:\-\[\]%]{1,253}$")


def _number(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise typer.BadParameter(f"expected a number, got {text!r}") from None


def number_in(
    low: float, high: float, *, low_open: bool = False, unit: str = ""
) -> Callable[[str], float]:
    """A parser for a finite number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    suffix = f" {unit}" if unit else ""

    def parse(text: str) -> float:
        value = _number(text)
        below = value <= low if low_open else value < low
        if not math.isfinite(value) or below or value > high:
            bracket = "(" if low_open else "["
            raise typer.BadParameter(
                f"expected a finite number in {bracket}{low:g}, {high:g}]{suffix}, got {text}"
            )
        return value

    return parse


def choice(*names: str) -> Callable[[str], str]:
    """A parser accepting one of ``names``."""

    def parse(text: str) -> str:
        if text not in names:
            from cartesio_cli.errors import close_matches

            near = close_matches(text, names)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise typer.BadParameter(f"expected one of {', '.join(names)}, got {text!r}{hint}")
        return text

    return parse


def name_text(what: str, max_length: int = 256) -> Callable[[str], str]:
    """A parser for a non-empty printable name (no control characters)."""

    def parse(text: str) -> str:
        if not text or len(text) > max_length or not text.isprintable():
            raise typer.BadParameter(
                f"expected a {what}: 1 to {max_length} printable characters, got {text[:40]!r}"
            )
        return text

    return parse


def web_host(text: str) -> str:
    """An address to listen on: an IP address or a host name."""
    if not _HOST.match(text):
        raise typer.BadParameter(f"expected an IP address or host name, got {text[:40]!r}")
    return text


_ROS_NAME = re.compile(r"^/?[A-Za-z_~][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def ros_name(text: str) -> str:
    """A ROS 2 topic or service name (``/cartesian/solution``)."""
    if len(text) > 255 or not _ROS_NAME.match(text):
        raise typer.BadParameter(
            f"expected a ROS 2 name such as /cartesian/solution, got {text[:60]!r}"
        )
    return text


def output_path(text: str) -> Path:
    """A path that can be created: its first existing ancestor is a writable directory."""
    if not text or "\x00" in text:
        raise typer.BadParameter(f"expected a path, got {text[:40]!r}")
    path = Path(text)
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise typer.BadParameter(f"cannot create {text}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK):
        raise typer.BadParameter(f"cannot create {text}: {ancestor} is not writable")
    return path


def input_path(text: str) -> Path:
    """A path given as input (its content is checked by whatever reads it)."""
    if not text or "\x00" in text:
        raise typer.BadParameter(f"expected a path, got {text[:40]!r}")
    return Path(text)


def _given_or_shipped(text: str, folder: str, suffix: str) -> Path:
    """``text`` as a path if it exists, else the shipped file it names, else as given."""
    path = input_path(text)
    if path.exists():
        return path
    from cartesio_cli.shipped import shipped

    bare = text if text.endswith(suffix) else text + suffix
    for candidate in (shipped(text), shipped(folder, bare)):
        if candidate.is_file():
            return candidate
    return path  # whatever reads it says it is missing


def stack_path(text: str) -> Path:
    """A stack file, or a shipped stack by name (``panda``, ``stacks/panda.yaml``)."""
    return _given_or_shipped(text, "stacks", ".yaml")


def robot_path(text: str) -> Path:
    """A robot file, or a shipped robot by name (``panda``, ``robots/panda.yaml``)."""
    return _given_or_shipped(text, "robots", ".yaml")


def behaviour_path(text: str) -> Path:
    """A behaviour file, or a shipped one by name (``pick_box``, ``behaviors/pick_box.py``)."""
    return _given_or_shipped(text, "behaviors", ".py")


def stack_folders(paths: list[Path] | None) -> tuple[Path, ...]:
    """``--stack-dir`` values, each an existing folder."""
    for path in paths or []:
        if not path.is_dir():
            raise CartesioError(f"--stack-dir {path}: not a folder")
    return tuple(paths or ())


def exclusive(**given: object) -> None:
    """Refuse options that exclude each other: ``exclusive(record=..., no_record=...)``."""
    present = [name for name, value in given.items() if value not in (None, False)]
    if len(present) > 1:
        flags = " and ".join("--" + name.replace("_", "-") for name in present)
        raise CartesioError(f"{flags} exclude each other")


# ---------------------------------------------------------------------- the options
StackArg = Annotated[
    Path,
    typer.Argument(
        help="Stack file (CartesI/O problem description), or a shipped stack's name.",
        parser=stack_path,
    ),
]
LocalStackArg = Annotated[
    Path | None,
    typer.Argument(
        help="Stack file (or a shipped stack's name): run its controller here, in the background.",
        parser=stack_path,
    ),
]
RobotOpt = Annotated[
    Path | None,
    typer.Option(
        "--robot", help="Robot file, or a shipped robot's name (panda).", parser=robot_path
    ),
]
UrdfOpt = Annotated[
    str | None,
    typer.Option(
        "--urdf",
        help="URDF (path or package:// URI), instead of a robot file.",
        parser=name_text("URDF path or URI", 4096),
    ),
]
SrdfOpt = Annotated[
    str | None,
    typer.Option(
        "--srdf", help="SRDF to go with --urdf.", parser=name_text("SRDF path or URI", 4096)
    ),
]
FloatingOpt = Annotated[
    bool, typer.Option("--floating-base", help="With --urdf: add a free-flyer root joint.")
]
HomeOpt = Annotated[
    str | None,
    typer.Option(
        "--home",
        help="With --srdf: group_state used as home posture.",
        parser=name_text("group_state name"),
    ),
]
ROBOT_OPTIONS: tuple[tuple[str, Any, Any], ...] = (
    ("robot_file", RobotOpt, None),
    ("urdf", UrdfOpt, None),
    ("srdf", SrdfOpt, None),
    ("floating_base", FloatingOpt, False),
    ("home", HomeOpt, None),
)


def robot_source(
    robot_file: Path | None = None,
    urdf: str | None = None,
    srdf: str | None = None,
    floating_base: bool = False,
    home: str | None = None,
) -> RobotSource | None:
    """The robot the options name (``None``: the stack's ``robot:``); refuses a mix."""
    exclusive(robot=robot_file, urdf=urdf)
    if urdf is None and (srdf is not None or floating_base or home is not None):
        flags = (("--srdf", srdf), ("--floating-base", floating_base), ("--home", home))
        raise CartesioError(f"{', '.join(f for f, v in flags if v)} only apply with --urdf")
    if robot_file is None and urdf is None:
        return None
    from cartesio_cli.robot.source import RobotSource

    return RobotSource(robot_file, urdf, srdf, floating_base, home)


#: One option of a group: (parameter name, its ``Annotated`` typer type, its default).
GroupOption = tuple[str, Any, Any]


def option_group(
    options: Sequence[GroupOption], into: str, build: Callable[..., Any], **names: Any
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A decorator giving a command a group of options defined once (e.g. the robot's).

    The command declares one plain parameter ``into``; the CLI shows the group's options in its
    place, and the command receives ``build(**their values)`` in it. ``names`` resolve the
    command's annotations that are only imported for type checking.
    """

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        signature = inspect.signature(command)
        hints = typing.get_type_hints(command, localns=names, include_extras=True)
        kept = [
            p.replace(annotation=hints.get(p.name, p.annotation))
            for p in signature.parameters.values()
            if p.name != into
        ]
        added = [
            inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=a)
            for name, a, default in options
        ]

        @functools.wraps(command)
        def with_group(*args: Any, **kwargs: Any) -> Any:
            given = {name: kwargs.pop(name, default) for name, _, default in options}
            return command(*args, **{into: build(**given)}, **kwargs)

        parameters = kept + added
        with_group.__signature__ = signature.replace(  # type: ignore[attr-defined]
            parameters=parameters, return_annotation=None
        )
        with_group.__annotations__ = {p.name: p.annotation for p in parameters} | {"return": None}
        return with_group

    return decorate


def robot_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Give a command the robot options, defined once here: ``--robot FILE`` or ``--urdf FILE
    [--srdf FILE [--home STATE]] [--floating-base]``.

    The command declares one parameter ``robot: RobotSource | None`` (not an option) and
    receives them in it (:func:`robot_source`; ``None``: the stack's ``robot:``).
    """
    from cartesio_cli.robot.source import RobotSource

    return option_group(ROBOT_OPTIONS, "robot", robot_source, RobotSource=RobotSource)(command)


#: Parsers of a control rate (Hz) and of a time span (s): positive, at most the maxima above.
rate_hz = number_in(0, MAX_RATE, low_open=True, unit="Hz")
duration_s = number_in(0, MAX_SECONDS, low_open=True, unit="s")


def rate_option(help: str, *flags: str) -> Any:
    """A rate option (Hz): a finite number in (0, MAX_RATE]."""
    return typer.Option(*flags, help=help, parser=rate_hz)


def duration_option(help: str, *flags: str) -> Any:
    """A time-span option (s): a finite number in (0, MAX_SECONDS]."""
    return typer.Option(*flags, help=help, parser=duration_s)


RateOpt = Annotated[float, rate_option("Control rate, Hz.", "--rate")]
OptionalRateOpt = Annotated[
    float | None, rate_option("Control rate, Hz (default: the behaviour's).", "--rate")
]
DurationOpt = Annotated[
    float | None,
    duration_option("Control time to run, s (default 5; with --ros: until Ctrl-C).", "--duration"),
]
FeedbackOpt = Annotated[
    bool, typer.Option("--feedback", help="Feed the measured state back (closed loop).")
]
PacedOpt = Annotated[bool, typer.Option("--realtime", help="Pace the loop to wall-clock time.")]
ViewerOpt = Annotated[
    bool, typer.Option("--viewer", help="Open MuJoCo's viewer (needs a display).")
]
RosOpt = Annotated[
    bool, typer.Option("--ros", help="Serve the ROS 2 API under /cartesian (real time).")
]


def backend_option(help: str) -> Any:
    """The ``--backend`` option (``kinematic`` or ``mujoco``), with a command's own help."""
    return typer.Option("--backend", help=help, parser=choice(*BACKENDS))


BackendOpt = Annotated[str, backend_option("kinematic or mujoco.")]
BehaviourBackendOpt = Annotated[
    str, backend_option("kinematic or mujoco (in-process runs; behaviours are meant for physics).")
]
OptionalBackendOpt = Annotated[
    str | None, backend_option("Override the recorded backend (kinematic, mujoco).")
]
DomainOpt = Annotated[
    int | None,
    typer.Option(
        "--domain-id",
        help=f"ROS_DOMAIN_ID, 0..{MAX_DOMAIN_ID} (default: the environment's).",
        min=0,
        max=MAX_DOMAIN_ID,
    ),
]
StackDirOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--stack-dir",
        help="A folder whose stack files remote clients may load (load_controller); "
        "repeatable. By default only the started stack.",
        parser=input_path,
    ),
]
SubnetOpt = Annotated[
    bool, typer.Option("--subnet", help="Discover peers on the subnet, not only this host.")
]
ConnectOpt = Annotated[
    bool,
    typer.Option("--connect", help="Talk to a running controller server (ROS 2) instead."),
]
PlayTargetsOpt = Annotated[
    bool,
    typer.Option("--play-targets", help="Play the stack's 'targets:' (skipped by default)."),
]
SpeedOpt = Annotated[
    float,
    typer.Option(
        "--speed", help="Initial linear speed, m/s.", parser=number_in(0, 10, low_open=True)
    ),
]
WebOpt = Annotated[
    bool,
    typer.Option("--web", help="Serve the 3-D page (robot, markers, sliders) while running."),
]
WebPortOpt = Annotated[
    int, typer.Option("--web-port", help="Port of the web page.", min=1, max=65535)
]
WebHostOpt = Annotated[
    str,
    typer.Option(
        "--web-host",
        help="Address to listen on; the default serves this machine only. 0.0.0.0 (or a "
        "LAN address) opens the page, unauthenticated, to the network.",
        parser=web_host,
    ),
]
RecordOpt = Annotated[
    Path | None,
    typer.Option("--record", help="Bag folder (default bags/<name>-<time>).", parser=output_path),
]
NoRecordOpt = Annotated[bool, typer.Option("--no-record", help="Do not record the run.")]
BagStorageOpt = Annotated[
    str, typer.Option("--bag-storage", help="mcap or sqlite3.", parser=choice(*BAG_STORAGES))
]
VideoOpt = Annotated[
    Path | None,
    typer.Option("--video", help="Write an MP4 of the simulation (MuJoCo).", parser=output_path),
]
SnapshotOpt = Annotated[
    Path | None,
    typer.Option("--snapshot", help="Save a PNG of the final state (MuJoCo).", parser=output_path),
]
TimeoutOpt = Annotated[
    float,
    duration_option("Seconds to wait for an answer.", "--timeout"),
]


def core_name(text: str) -> str:
    """A control process name: 1 to 80 printable characters, no ``/``."""
    name = name_text("control process name", 80)(text)
    if "/" in name:
        raise typer.BadParameter(f"a control process name has no '/', got {text!r}")
    return name


CoreNameOpt = Annotated[
    str | None,
    typer.Option(
        "--name",
        help="Name clients use to reach the control process (default: cartesio-<pid>).",
        parser=core_name,
    ),
]
AttachOpt = Annotated[
    str | None,
    typer.Option(
        "--attach",
        help="Serve the running control process of this name (no stack: it has one).",
        parser=core_name,
    ),
]
RtCpuOpt = Annotated[
    int | None,
    typer.Option("--rt-cpu", help="Pin the control process to this CPU.", min=0, max=4095),
]
RtPriorityOpt = Annotated[
    int | None,
    typer.Option(
        "--rt-priority",
        help="SCHED_FIFO priority 1-99 of the control process (falls back, saying so).",
        min=1,
        max=99,
    ),
]
RtLockOpt = Annotated[
    bool, typer.Option("--rt-lock-memory", help="mlockall the control process's memory.")
]
