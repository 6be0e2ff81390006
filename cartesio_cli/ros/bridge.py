"""The ROS side's only way into the control loop: commands become futures, state is read
from snapshots. Nothing here touches a task handle; the loop thread applies every command.
"""

from __future__ import annotations

import json
import queue
from collections.abc import Iterable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot

MAX_QUEUED_ERRORS = 1000  # rejection messages waiting for the errors topic


@dataclass(frozen=True)
class CallResult:
    """How a command ended: applied (with its JSON-friendly value) or rejected (message)."""

    success: bool
    message: str = ""
    value: Any = None
    tick: int = 0  # snapshots of this tick or later show the command's effect


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {rules.quote(str(exc), 200)}"


def jsonable(value: Any) -> Any:
    """A command's return value as JSON-friendly data."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    try:
        json.dumps(value)
    except TypeError:
        return str(value)
    return value


@dataclass(frozen=True)
class StackPolicy:
    """Which stack files a remote client may name in ``load_controller``.

    Only the stacks the server was started with, and files under the folders named at start
    (``--stack-dir``): a remote client must not read the server's other files, nor learn
    whether they exist (every refusal reads the same).
    """

    stacks: tuple[Path, ...] = ()
    folders: tuple[Path, ...] = ()

    def resolve(self, name: str) -> Path:
        """The allowed file ``name`` stands for (absolute), or a :class:`CartesioError`."""
        candidates = [Path(name)] if Path(name).is_absolute() else []
        candidates += [folder / name for folder in self.folders]
        candidates += [s for s in self.stacks if s.name == name or str(s) == name]
        for candidate in candidates:
            try:
                resolved = candidate.resolve()
            except (OSError, RuntimeError, ValueError):
                continue
            if resolved in self.stacks or any(resolved.is_relative_to(f) for f in self.folders):
                return resolved
        raise CartesioError(
            f"stack {rules.quote(name)} is not one this server may load: only the stacks it "
            "was started with and files under its --stack-dir folders"
        )

    @classmethod
    def of(cls, stacks: Iterable[Path | None], folders: Iterable[Path]) -> StackPolicy:
        """A policy from the started stacks and the ``--stack-dir`` folders."""
        return cls(
            tuple(Path(s).resolve() for s in stacks if s is not None),
            tuple(Path(f).resolve() for f in folders),
        )


class LoopBridge:
    """Submits commands to a :class:`RealtimeRunner` and reports rejected ones."""

    def __init__(
        self, runner: RealtimeRunner, source: str = "ros", stacks: StackPolicy | None = None
    ) -> None:
        self.runner = runner
        self.source = source
        self.stacks = stacks or StackPolicy()
        self.rejected = 0
        self.errors: queue.SimpleQueue[str] = queue.SimpleQueue()

    def command(self, method: str, task: str | None = None, **args: Any) -> Command:
        """A command from this bridge's source."""
        return Command(method, task, args, self.source)

    def submit(self, command: Command) -> Future[Any]:
        """Queue a command (raises :class:`CartesioError` if invalid, not allowed from a
        remote client, or if the queue is full)."""
        if command.method == "load_controller" and command.task is None:
            command.validate()
            stack = command.args.get("stack")
            if stack:
                allowed = str(self.stacks.resolve(stack))
                command = Command(
                    command.method, None, {**command.args, "stack": allowed}, command.source
                )
        return self.runner.submit(command)

    def call(self, command: Command, timeout: float = 2.0) -> CallResult:
        """Apply a command and wait for it; every failure becomes a rejected result."""
        try:
            future = self.submit(command)
        except CartesioError as exc:
            return self.reject(exc.format())
        except Exception as exc:  # the input broke something: say so, never raise into ROS
            return self.reject(f"command {rules.quote(command.method)} refused: {_describe(exc)}")
        try:
            value = future.result(timeout)
        except CartesioError as exc:
            return self.reject(exc.format())
        except FutureTimeout:
            if future.cancel():  # not applied yet: it never will be
                return self.reject(f"no answer from the control loop within {timeout:g} s")
            return self.reject(
                f"no answer from the control loop within {timeout:g} s (the command was "
                "applied and may still complete)"
            )
        except Exception as exc:
            return self.reject(f"command {rules.quote(command.method)} failed: {_describe(exc)}")
        return CallResult(True, "", jsonable(value), self.runner.loop.ticks + 1)

    def reject(self, message: str) -> CallResult:
        """Count and report a rejected input; the result to send back."""
        self.report(message)
        return CallResult(False, message)

    def report(self, message: str) -> None:
        """Count a rejected input and queue its message for the ``errors`` topic (any thread)."""
        self.rejected += 1
        if self.errors.qsize() < MAX_QUEUED_ERRORS:  # a flood of bad input costs no memory
            self.errors.put(rules.safe_text(message))

    @property
    def latest(self) -> Snapshot:
        """The latest snapshot (the runner publishes one before it starts)."""
        snapshot = self.runner.latest
        if snapshot is None:
            raise CartesioError("the control loop has not published any state yet")
        return snapshot

    def task(self, name: str) -> TaskSnapshot:
        """A task's latest state (a clear error if the running controller has no such task)."""
        task = self.latest.tasks.get(name)
        if task is None:
            raise CartesioError(
                "the running controller has no such task (a load_controller removed it?)",
                task=name,
            )
        return task
