"""``cartesio info``: what a recording holds (topics, counts, rates, duration, run settings)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text

from cartesio_cli.record.bag import Bag, bag_files, custom_data, recording_metadata


@dataclass
class BagInfo:
    """A summary of one bag."""

    path: Path
    storage: str
    size: int
    duration: float
    start: float
    messages: int
    topics: dict[str, tuple[str, int]]
    metadata: dict[str, Any] = field(default_factory=dict)
    state: str = "closed"
    recovered_messages: int | None = None


def bag_info(path: str | Path) -> BagInfo:
    """Read the summary of a bag (recovering it first if its writer was killed)."""
    files = bag_files(path)
    with Bag(files.folder) as bag:
        reader = bag.reader
        topics = dict(bag.topics)
        recovered = bag.recovery.messages if bag.recovery is not None else None
        duration = reader.duration / 1e9 if reader.message_count else 0.0
        start = reader.start_time / 1e9 if reader.message_count else 0.0
        messages = reader.message_count
    try:
        meta = recording_metadata(files.folder)
    except Exception:
        meta = {}
    size = sum(p.stat().st_size for p in files.folder.iterdir() if p.is_file())
    state = custom_data(files.folder).get("cartesio.state", "closed")
    return BagInfo(
        files.folder, files.storage, size, duration, start, messages, topics, meta, state, recovered
    )


def render(info: BagInfo) -> Group:
    """A rich renderable of :class:`BagInfo`."""
    meta = info.metadata
    lines = [
        Text.from_markup(f"[bold]{info.path}[/] ({info.storage}, {info.size / 1e6:.2f} MB)"),
        Text(
            f"duration {info.duration:.3f} s from t={info.start:.3f} s, "
            f"{info.messages} messages, state {info.state}"
        ),
    ]
    if info.recovered_messages is not None:
        lines.append(
            Text.from_markup(
                f"[yellow]recovered:[/] the writer did not finish this bag; "
                f"{info.recovered_messages} messages kept"
            )
        )
    if meta:
        robot, stack = meta.get("robot", {}), meta.get("stack", {})
        git = meta.get("git", {})
        lines.append(
            Text(
                f"robot {robot.get('name', '?')} ({robot.get('repo_path') or robot.get('path')}), "
                f"stack {stack.get('repo_path') or stack.get('path') or '(in code)'}, "
                f"controller {meta.get('controller')}, backend {meta.get('backend')}, "
                f"{meta.get('rate', 0):g} Hz"
            )
        )
        versions = meta.get("versions", {})
        lines.append(
            Text(
                f"git {git.get('revision', '?')[:12]}{' (dirty)' if git.get('dirty') else ''}, "
                + ", ".join(f"{k} {v}" for k, v in versions.items())
            )
        )
        if "replay_of" in meta:
            lines.append(Text(f"replay of {meta['replay_of'].get('path')}"))
    table = Table(title="topics")
    for column in ("topic", "type", "messages", "rate"):
        table.add_column(column, justify="right" if column in ("messages", "rate") else "left")
    for name, (msgtype, count) in sorted(info.topics.items()):
        rate = f"{(count - 1) / info.duration:.1f} Hz" if info.duration > 0 and count > 1 else "-"
        table.add_row(name, msgtype, str(count), rate)
    return Group(*lines, table)
