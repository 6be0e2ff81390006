"""What the peer workers of ``bench/bench_torque.py`` share: the protocol and the timing loop.

A worker runs in its peer's own venv (``bench/.venvs/<peer>``, made by ``setup.sh``) and
imports only numpy, the standard library and its peer: nothing of cartesio. The driver
writes one JSON object per line on the worker's stdin and reads one per line from its
stdout:

* the first line is the problem (``bench_torque.py``'s ``problem_message``); the worker
  answers ``{"ready": true, "library": ..., "versions": {...}, ...}`` or ``{"error": ...}``;
* ``{"cmd": "solve"}``: one tick, answered with its outputs (:class:`Tick`);
* ``{"cmd": "time", "ticks": N}``: N ticks back to back, the cyclic GC paused, answered
  with each tick's duration in ns (``time.perf_counter_ns`` around the tick);
* ``{"cmd": "quit"}``: exit.

The protocol runs on a private copy of the stdout file descriptor: fd 1 itself is sent to
stderr, so whatever the C++ libraries print cannot corrupt the replies.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Protocol, TextIO

import numpy as np


@dataclass
class Tick:
    """One tick's outputs, in the driver's conventions.

    ``tau``: joint torques, in the problem's ``joint_names`` order; ``qdd``: the
    acceleration in Pinocchio's velocity layout (base twist in the base frame first, then
    the joints in the problem's order); ``wrenches``: per contact, force and moment at the
    contact frame's origin (the problem's ``contacts[k].frame``), world axes.
    """

    tau: np.ndarray
    qdd: np.ndarray
    wrenches: list[np.ndarray]
    status: str

    def message(self) -> dict[str, Any]:
        """The JSON reply."""
        return {
            "tau": self.tau.tolist(),
            "qdd": self.qdd.tolist(),
            "wrenches": [w.tolist() for w in self.wrenches],
            "status": self.status,
        }


class Controller(Protocol):
    """A peer's controller on the problem: ``tick`` is what is timed."""

    def tick(self) -> None:
        """One control tick at the problem's state."""
        ...

    def outputs(self) -> Tick:
        """The last tick's solution."""
        ...


def versions(*packages: str) -> dict[str, str]:
    """Installed versions of ``packages`` (``?`` if one is not found)."""
    found = {}
    for name in packages:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "?"
    return found


def private_stdout() -> TextIO:
    """A text stream on a copy of fd 1, with fd 1 (C/C++ ``printf``/``std::cout``) and
    ``sys.stdout`` sent to stderr from now on."""
    channel = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return channel


def time_ticks(tick: Callable[[], None], count: int) -> list[int]:
    """Durations (ns) of ``count`` ticks, the cyclic garbage collector paused."""
    clock = time.perf_counter_ns
    out = [0] * count
    gc.collect()
    gc.disable()
    try:
        for i in range(count):
            t0 = clock()
            tick()
            out[i] = clock() - t0
    finally:
        gc.enable()
    return out


def vector(values: list[float]) -> np.ndarray:
    """A float64 array from a JSON list."""
    return np.asarray(values, dtype=float)


def pose(values: list[list[float]]) -> np.ndarray:
    """A 4x4 homogeneous matrix from a JSON list of rows."""
    matrix = np.asarray(values, dtype=float)
    if matrix.shape != (4, 4):
        raise ValueError(f"expected a 4x4 pose, got shape {matrix.shape}")
    return matrix


def serve(build: Callable[[dict[str, Any]], tuple[Controller, dict[str, Any]]]) -> None:
    """Run the protocol: ``build(problem)`` gives the controller and the ``ready`` fields."""
    channel = private_stdout()

    def reply(message: dict[str, Any]) -> None:
        """One JSON line to the driver."""
        channel.write(json.dumps(message) + "\n")
        channel.flush()

    line = sys.stdin.readline()
    if not line:
        return
    try:
        controller, info = build(json.loads(line))
    except Exception as exc:  # reported to the driver, which skips this peer
        traceback.print_exc()
        reply({"error": f"{type(exc).__name__}: {exc}"})
        return
    reply({"ready": True, "python": sys.executable, "prefix": sys.prefix, **info})
    for line in sys.stdin:
        request = json.loads(line)
        cmd = request.get("cmd")
        try:
            if cmd == "solve":
                controller.tick()
                reply(controller.outputs().message())
            elif cmd == "time":
                reply({"ns": time_ticks(controller.tick, int(request["ticks"]))})
            elif cmd == "quit":
                break
            else:
                reply({"error": f"unknown command {cmd!r}"})
        except Exception as exc:
            traceback.print_exc()
            reply({"error": f"{type(exc).__name__}: {exc}"})
