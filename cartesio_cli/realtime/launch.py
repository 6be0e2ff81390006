"""Start a control process (``python -m cartesio_cli.control_process``) and stop it by its PID.

The child is asked to end with its parent (``--die-with-parent``), so a launcher killed with
``kill -9`` leaves no loop running behind it; its name is unique to the launcher by default.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from cartesio_cli.errors import CartesioError

if TYPE_CHECKING:
    from cartesio_cli.robot.source import RobotSource

READY_TIMEOUT = 120.0  # s: loading CENTAURO and building MuJoCo take a few seconds


def robot_arguments(robot: RobotSource | None) -> list[str]:
    """The command-line options that give a control process the same robot."""
    if robot is None:
        return []
    args: list[str] = []
    if robot.robot_file is not None:
        args += ["--robot", str(robot.robot_file)]
    if robot.urdf is not None:
        args += ["--urdf", robot.urdf]
    if robot.srdf is not None:
        args += ["--srdf", robot.srdf]
    if robot.floating_base:
        args.append("--floating-base")
    if robot.home is not None:
        args += ["--home", robot.home]
    return args


@dataclass
class CoreOptions:
    """How to start a control process (the options of ``python -m
    cartesio_cli.control_process``)."""

    stack: Path
    name: str | None = None
    rate: float = 1000.0
    backend: str = "kinematic"
    feedback: bool = False
    robot: RobotSource | None = None
    play_targets: bool = False
    record: Path | None = None
    bag_storage: str = "mcap"
    rt_cpu: int | None = None
    rt_priority: int | None = None
    rt_lock_memory: bool = False
    task_frames: bool = False
    extra: list[str] = field(default_factory=list)

    def arguments(self, name: str) -> list[str]:
        """The command line."""
        args = [str(self.stack), "--name", name, "--rate", repr(self.rate)]
        args += ["--backend", self.backend, "--die-with-parent", *robot_arguments(self.robot)]
        if self.play_targets:
            args.append("--play-targets")
        if self.feedback:
            args.append("--feedback")
        if self.record is not None:
            args += ["--record", str(self.record), "--bag-storage", self.bag_storage]
        if self.rt_cpu is not None:
            args += ["--rt-cpu", str(self.rt_cpu)]
        if self.rt_priority is not None:
            args += ["--rt-priority", str(self.rt_priority)]
        if self.rt_lock_memory:
            args.append("--rt-lock-memory")
        if self.task_frames:
            args.append("--task-frames")
        return args + self.extra


class CoreProcess:
    """A control process started by this one: :meth:`start`, then :meth:`stop`."""

    def __init__(self, options: CoreOptions) -> None:
        self.options = options
        self.name = options.name or f"cartesio-{os.getpid()}-{id(self) % 10_000}"
        self.proc: subprocess.Popen[str] | None = None
        self.ready: dict[str, Any] = {}
        self.timing: dict[str, Any] | None = None
        self._errors: deque[str] = deque(maxlen=20)
        self._lines: deque[str] = deque()
        self._got_line = threading.Event()

    def start(self) -> CoreProcess:
        """Spawn the process and wait until it serves (a clear error if it fails to)."""
        command = [sys.executable, "-m", "cartesio_cli.control_process"]
        self.proc = subprocess.Popen(
            command + self.options.arguments(self.name),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None and self.proc.stderr is not None
        threading.Thread(target=self._read, args=(self.proc.stdout, True), daemon=True).start()
        threading.Thread(target=self._read, args=(self.proc.stderr, False), daemon=True).start()
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            if time.monotonic() > deadline:
                self.stop()
                raise CartesioError("the control process did not start in time")
            self._got_line.wait(0.2)
            self._got_line.clear()
            while self._lines:
                line = self._lines.popleft()
                if line.startswith("{"):
                    self.ready = json.loads(line)
                    return self
            if self.proc.poll() is not None:
                self.proc.wait()
                raise CartesioError(
                    "the control process failed to start: " + " | ".join(self._errors)
                )

    def _read(self, stream: IO[str], is_stdout: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            if is_stdout and line.startswith("timing: "):
                self.timing = json.loads(line[len("timing: ") :])
            elif is_stdout:
                self._lines.append(line)
            else:
                self._errors.append(line)
            self._got_line.set()
        self._got_line.set()  # end of stream: the process ended

    @property
    def pid(self) -> int:
        """The process id."""
        assert self.proc is not None
        return self.proc.pid

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM, wait (SIGKILL after ``timeout``); the exit code."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode
