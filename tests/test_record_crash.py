"""Crash safety: SIGINT/SIGTERM close the bag; after kill -9 it is readable up to the kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT

from cartesio_cli.record import topics
from cartesio_cli.record.bag import Bag, custom_data, is_finished

FLUSH = 0.1
SCRIPT = f"""
import sys
from cartesio_cli.record import attach_recorder
from cartesio_cli.parts import WallClockPacing
from cartesio_cli.session import Session

session = Session.build({str(ROOT / "stacks" / "panda.yaml")!r})
recorder = attach_recorder(session, sys.argv[1], flush_interval={FLUSH})
session.attach(WallClockPacing())
def report(loop):
    if loop.ticks % 50 == 0:
        print(f"t={{loop.time:.3f}} writer={{recorder._proc.pid}}", flush=True)
session.observers.append(report)
session.run(60.0)
"""


def _start(path: Path) -> tuple[subprocess.Popen[str], float, int]:
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=dict(os.environ),
    )
    assert proc.stdout is not None
    last, writer = 0.0, 0
    deadline = time.monotonic() + 60
    while last < 1.0 and time.monotonic() < deadline:  # one second of control time
        line = proc.stdout.readline()
        if not line:
            break
        stamp, pid = line.split()
        last, writer = float(stamp[2:]), int(pid.split("=")[1])
    assert last >= 1.0, "the recording did not start"
    return proc, last, writer


def _end_time(path: Path) -> float:
    with Bag(path) as bag:
        stamps = [stamp for _, stamp, _ in bag.raw([topics.JOINT_STATES])]
    return max(stamps) / 1e9


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_close_the_bag(tmp_path: Path, sig: signal.Signals) -> None:
    proc, last, _ = _start(tmp_path / "bag")
    proc.send_signal(sig)
    proc.communicate(timeout=30)
    assert is_finished(tmp_path / "bag")
    assert custom_data(tmp_path / "bag")["cartesio.state"] == "closed"
    assert _end_time(tmp_path / "bag") >= last


def test_kill_9_of_the_run_still_finishes_the_bag(tmp_path: Path) -> None:
    proc, last, writer = _start(tmp_path / "bag")
    proc.kill()
    proc.wait(10)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and _alive(writer):
        time.sleep(0.05)
    assert is_finished(tmp_path / "bag")  # the writer saw its stdin close and finished
    assert _end_time(tmp_path / "bag") >= last


def test_kill_9_of_everything_leaves_a_readable_bag(tmp_path: Path) -> None:
    proc, last, writer = _start(tmp_path / "bag")
    os.kill(writer, signal.SIGKILL)
    proc.kill()
    proc.wait(10)
    assert not is_finished(tmp_path / "bag")
    end = _end_time(tmp_path / "bag")  # recovers the bag in place
    assert custom_data(tmp_path / "bag")["cartesio.state"] == "recovered"
    assert end >= last - FLUSH - 0.3, (end, last)
    assert is_finished(tmp_path / "bag")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
