"""Replay: re-run a recording's commands against a fresh controller, into a new bag.

The controller is rebuilt from the bag's metadata (robot file and stack *texts*, rate,
backend, controller), the stack's own ``targets:`` run by themselves, and every recorded
command is queued right before the tick that applied it. The kinematic backend reproduces
the recording exactly (bit for bit on the same machine); MuJoCo is deterministic too, so
the same build reproduces it, and other builds stay within ~1e-6 (see docs/recording.md).

It sits above the session (it builds the one it re-runs), next to :mod:`cartesio_cli.parts`;
the bag reading and writing it uses are in :mod:`cartesio_cli.record`.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cartesio_cli.backends.base import simulation_of
from cartesio_cli.errors import CartesioError
from cartesio_cli.record import topics
from cartesio_cli.record.bag import Bag, recording_metadata
from cartesio_cli.record.metadata import collect_metadata, project_root
from cartesio_cli.record.recorder import Recorder, RecorderStats
from cartesio_cli.robot.config import RobotConfig
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.runtime.commands import Command
from cartesio_cli.session import Session
from cartesio_cli.stack.loader import load_problem
from cartesio_cli.stack.problem import Problem
from cartesio_cli.yamlfile import load_yaml


@dataclass
class _TextRobotSource(RobotSource):
    """A robot file given as its recorded text (relative paths resolve against ``base``)."""

    text: str = ""
    base: Path | None = None
    origin: Path | None = None

    def config(self, problem: Problem | None = None) -> RobotConfig:
        data = load_yaml(self.text, self.origin)
        if not isinstance(data, dict):
            raise CartesioError("the recorded robot file is not a mapping", file=self.origin)
        return RobotConfig.from_dict(data, base_dir=self.base, source=self.origin)


def _candidates(entry: dict[str, Any]) -> list[Path]:
    paths = []
    if entry.get("path"):
        paths.append(Path(entry["path"]))
    if entry.get("repo_path"):
        paths += [project_root() / entry["repo_path"], Path.cwd() / entry["repo_path"]]
    return paths


def _locate(entry: dict[str, Any]) -> tuple[Path | None, Path | None]:
    """(a file with the recorded content, an existing file at a recorded place)."""
    existing = None
    for path in _candidates(entry):
        if not path.is_file():
            continue
        existing = existing or path
        if hashlib.sha256(path.read_bytes()).hexdigest() == entry.get("sha256"):
            return path, path
    return None, existing


def robot_source(meta: dict[str, Any]) -> RobotSource:
    """Where the replay's robot comes from: the recorded robot file, as it was."""
    entry = meta.get("robot", {})
    if entry.get("text") is not None:
        same, existing = _locate(entry)
        if same is not None:
            return RobotSource(robot_file=same)
        where = existing or next(iter(_candidates(entry)), None)
        base = where.parent if where is not None else Path.cwd()
        return _TextRobotSource(text=entry["text"], base=base, origin=where)
    urdf = _described_file(entry.get("urdf", {}))
    if not urdf:
        raise CartesioError("the recording names no robot file and no URDF")
    return RobotSource(
        urdf=urdf,
        srdf=_described_file(entry.get("srdf", {})),
        floating_base=bool(entry.get("floating_base")),
        home=entry.get("home"),
    )


def _described_file(entry: dict[str, Any]) -> str | None:
    """A recorded URDF/SRDF: its URI, path in this checkout, or absolute path."""
    if entry.get("uri"):
        return str(entry["uri"])
    if entry.get("repo_path"):
        return str(project_root() / entry["repo_path"])
    return entry.get("path")


def stack_problem(meta: dict[str, Any], override: Path | None, workdir: Path) -> Problem:
    """The replay's stack: ``override``, else the recorded stack text."""
    if override is not None:
        return load_problem(override)
    entry = meta.get("stack", {})
    same, _ = _locate(entry)
    if same is not None:
        return load_problem(same)
    text = entry.get("text")
    if text is None:
        raise CartesioError("the recording has no stack text (the stack was built in code)")
    name = Path(entry.get("path") or entry.get("repo_path") or "stack.yaml").name
    path = workdir / name
    path.write_text(text)
    return load_problem(path)


def session_from_metadata(
    meta: dict[str, Any],
    stack: Path | None = None,
    backend: str | None = None,
    workdir: Path | None = None,
    robot: RobotSource | None = None,
) -> Session:
    """A fresh session built like the recorded one (``robot``: its :func:`robot_source`)."""
    with tempfile.TemporaryDirectory() as tmp:
        problem = stack_problem(meta, stack, workdir or Path(tmp))
        session = Session.build(
            problem,
            robot or robot_source(meta),
            rate=float(meta["rate"]),
            backend=backend or str(meta.get("backend", "kinematic")),
            feedback=bool(meta.get("feedback", False)),
        )
    controller = str(meta.get("controller", "ik"))
    if controller != session.loop.controller.name:
        session.loop.load_controller(controller)
    return session


@dataclass(frozen=True)
class Recorded:
    """What a replay needs from a bag: which ticks were recorded, and the commands."""

    ticks: set[int]
    last_tick: int
    commands: dict[int, list[Command]]
    transitions: list[tuple[float, str, str, str, str]]


def recorded_run(path: Path) -> Recorded:
    """Recorded ticks (from ``/cartesio/timing``), commands by tick, behaviour transitions."""
    ticks: set[int] = set()
    commands: dict[int, list[Command]] = defaultdict(list)
    transitions = []
    with Bag(path) as bag:
        for topic, stamp, msg in bag.messages([topics.TIMING, topics.COMMANDS, topics.TRANSITIONS]):
            if topic == topics.TIMING:
                ticks.add(int(msg.tick))
            elif topic == topics.COMMANDS:
                commands[int(msg.tick)].append(Command.from_json(msg.json))
            else:
                transitions.append((stamp / 1e9, msg.machine, msg.source, msg.target, msg.event))
    if not ticks:
        raise CartesioError("the recording has no ticks (empty /cartesio/timing)", file=path)
    return Recorded(ticks, max(ticks), dict(commands), transitions)


@dataclass(frozen=True)
class ReplayResult:
    """The replayed bag and what it holds."""

    path: Path
    ticks: int
    commands: int
    stats: RecorderStats | None


def replay(
    bag: str | Path,
    out: str | Path,
    stack: Path | None = None,
    backend: str | None = None,
    storage: str = "mcap",
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    """Re-run ``bag``'s commands on a fresh controller and record the run to ``out``."""
    bag, out = Path(bag), Path(out)
    meta = recording_metadata(bag)
    run = recorded_run(bag)
    robot = robot_source(meta)
    session = session_from_metadata(meta, stack, backend, robot=robot)
    loop = session.loop
    settings = meta.get("recorder", {})
    replay_meta = collect_metadata(session)
    if isinstance(robot, _TextRobotSource):  # built from the recorded text, not today's file
        replay_meta["robot"].update(text=robot.text, sha256=meta["robot"].get("sha256"))
    replay_meta["replay_of"] = {
        "path": str(bag.resolve()),
        "created": meta.get("created"),
        "git": meta.get("git"),
        "stack_override": str(stack) if stack is not None else None,
    }
    recorder = Recorder(
        out,
        replay_meta,
        storage=storage,
        realtime=False,
        tf_rate=float(settings.get("tf_rate", 100.0)),
    )
    recorder.start(
        loop,
        tuple(settings.get("frames", ())),
        simulation_of(session.backend),
        record_first=0 in run.ticks,
    )
    loop.command_listeners.append(recorder.on_command)
    for transition in run.transitions:  # what the behaviour did: carried over as it was
        recorder.record_transition(*transition)
    applied = 0
    try:
        while loop.ticks < run.last_tick:
            for command in run.commands.get(loop.ticks, ()):
                loop.commands.submit(command)
                applied += 1
            loop.tick()
            if loop.ticks in run.ticks:
                recorder.observe(loop)
            if progress is not None and loop.ticks % 100 == 0:
                progress(loop.ticks, run.last_tick)
    finally:
        stats = recorder.close()
        session.close()
    return ReplayResult(out, loop.ticks, applied, stats)


def metadata_json(path: Path) -> str:
    """The recording's metadata, pretty-printed."""
    return json.dumps(recording_metadata(path), indent=2)
