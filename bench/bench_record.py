"""Cost of recording a real-time run: CENTAURO at 1 kHz in the threaded runner, with and without.

Each mode runs the stack in a :class:`RealtimeRunner` for ``--duration`` seconds of wall
time in all, split into blocks of ``--block`` seconds that alternate without and with a
recorder (off, on, off, on, ...), so that a change of machine load hits both modes. Reported
per mode: ticks, compute-time percentiles (the runner's per-tick compute), overruns, period
jitter, CPU used by this process and by the writer processes, and for the recording: messages
written, records dropped, and whether every tick is in the bag (``lost`` = ticks + 1 -
recorded ``/joint_states``).

Run:  .venv/bin/python bench/bench_record.py [--duration 60] [--block 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from cartesio_cli.record import attach_recorder, topics
from cartesio_cli.record.bag import Bag
from cartesio_cli.runtime.runner import RealtimeRunner, TimingStats
from cartesio_cli.session import Session

ROOT = Path(__file__).resolve().parents[1]
console = Console(width=150)


@dataclass
class Block:
    """One run."""

    recording: bool
    ticks: int
    computes: list[float] = field(repr=False)
    overruns: int
    jitter_p99: float
    messages: int = 0
    dropped: int = 0
    recorded_ticks: int = 0
    bag_mb: float = 0.0
    cpu_main: float = 0.0  # seconds of CPU of this process
    cpu_writer: float = 0.0  # seconds of CPU of the writer process


def run_block(stack: Path, rate: float, duration: float, bag: Path | None) -> Block:
    """One real-time run of ``duration`` s, recorded to ``bag`` if given."""
    session = Session.build(stack, rate=rate)
    runner = RealtimeRunner(session.loop)
    runner.timing = TimingStats(session.loop.dt, window=int(duration * rate * 1.5) + 10)
    recorder = attach_recorder(session, bag, runner=runner) if bag is not None else None
    cpu0 = time.process_time()
    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    runner.start()
    time.sleep(duration)
    runner.stop()
    cpu_main = time.process_time() - cpu0
    if runner.error is not None:
        raise runner.error
    summary = runner.timing.summary()
    block = Block(
        recording=bag is not None,
        ticks=session.loop.ticks,
        computes=list(runner.timing.computes),
        overruns=summary.overruns,
        jitter_p99=summary.jitter_p99,
        cpu_main=cpu_main,
    )
    if recorder is not None and bag is not None:
        stats = recorder.close()
        assert stats is not None
        with Bag(bag) as reader:
            block.recorded_ticks = reader.topics[topics.JOINT_STATES][1]
        block.messages, block.dropped = stats.messages, stats.dropped + runner.dropped
        block.bag_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        block.cpu_writer = (children.ru_utime + children.ru_stime) - (
            children0.ru_utime + children0.ru_stime
        )
    return block


@dataclass
class Mode:
    """Blocks of one mode, pooled."""

    recording: bool
    ticks: int
    p50_us: float
    p99_us: float
    max_us: float
    overruns: int
    jitter_p99_us: float
    messages: int
    dropped: int
    lost: int
    bag_mb: float
    cpu_main_pct: float  # % of one core, this process
    cpu_writer_pct: float  # % of one core, the writer


def pool(blocks: list[Block], recording: bool, block_seconds: float) -> Mode:
    """Pool the blocks of one mode."""
    mine = [b for b in blocks if b.recording == recording]
    seconds = block_seconds * len(mine)
    computes = np.concatenate([np.asarray(b.computes) for b in mine]) * 1e6
    return Mode(
        recording=recording,
        ticks=sum(b.ticks for b in mine),
        p50_us=float(np.percentile(computes, 50)),
        p99_us=float(np.percentile(computes, 99)),
        max_us=float(computes.max()),
        overruns=sum(b.overruns for b in mine),
        jitter_p99_us=max(b.jitter_p99 for b in mine) * 1e6,
        messages=sum(b.messages for b in mine),
        dropped=sum(b.dropped for b in mine),
        lost=sum(b.ticks + 1 - b.recorded_ticks for b in mine) if recording else 0,
        bag_mb=sum(b.bag_mb for b in mine),
        cpu_main_pct=100 * sum(b.cpu_main for b in mine) / seconds,
        cpu_writer_pct=100 * sum(b.cpu_writer for b in mine) / seconds,
    )


def main() -> None:
    """Parse arguments, run the blocks, print and optionally save the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per mode")
    parser.add_argument("--block", type=float, default=10.0, help="seconds per block")
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--stack", type=Path, default=ROOT / "stacks" / "centauro.yaml")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args()

    workdir = Path(tempfile.mkdtemp(prefix="bench-record-"))
    load = os.getloadavg()[0]
    count = max(1, round(args.duration / args.block))
    seconds = args.duration / count
    blocks: list[Block] = []
    try:
        for i in range(count):
            for recording in (False, True):
                label = "with" if recording else "without"
                console.print(f"block {i + 1}/{count}: {seconds:g} s {label} recording")
                bag = workdir / f"bag{i}" if recording else None
                blocks.append(run_block(args.stack, args.rate, seconds, bag))
                if bag is not None:
                    shutil.rmtree(bag, ignore_errors=True)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    off, on = pool(blocks, False, seconds), pool(blocks, True, seconds)
    table = Table(
        title=f"{args.stack.name} at {args.rate:g} Hz, {count} × {seconds:g} s per mode "
        f"(load average before: {load:.1f})"
    )
    columns = ("mode", "ticks", "p50", "p99", "max", "overruns", "jitter p99", "CPU main",
               "CPU writer", "messages", "dropped", "lost", "bag")  # fmt: skip
    for column in columns:
        table.add_column(column, justify="left" if column == "mode" else "right")
    for mode in (off, on):
        table.add_row(
            "recording" if mode.recording else "no recording",
            str(mode.ticks),
            f"{mode.p50_us:.0f} µs",
            f"{mode.p99_us:.0f} µs",
            f"{mode.max_us:.0f} µs",
            str(mode.overruns),
            f"{mode.jitter_p99_us:.0f} µs",
            f"{mode.cpu_main_pct:.0f} %",
            f"{mode.cpu_writer_pct:.1f} %" if mode.recording else "-",
            str(mode.messages) if mode.recording else "-",
            str(mode.dropped) if mode.recording else "-",
            str(mode.lost) if mode.recording else "-",
            f"{mode.bag_mb:.0f} MB" if mode.recording else "-",
        )
    console.print(table)
    ratio = on.p99_us / off.p99_us
    console.print(
        f"p99 compute with recording: {ratio:.3f}× without "
        f"({'within' if ratio <= 1.10 else 'BEYOND'} the 10 % budget); "
        f"{'no message lost' if on.lost == 0 and on.dropped == 0 else 'MESSAGES LOST'}"
    )
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                {
                    "machine": platform.platform(),
                    "args": {k: str(v) for k, v in vars(args).items()},
                    "modes": [asdict(off), asdict(on)],
                    "p99_ratio": ratio,
                },
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
