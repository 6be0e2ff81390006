"""Task handles whose commands go through the loop (recorded, replayable), for in-process
drivers such as behaviours."""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

from cartesio_cli.runtime.commands import TASK_METHODS, command_from_call
from cartesio_cli.runtime.loop import ControlLoop

PLAN_WAIT = 30.0  # s a caller waits for its waypoints to be planned


class CommandingHandle:
    """A task handle whose commands go through :meth:`ControlLoop.execute` (so they are
    recorded and replayable); queries go straight to the handle."""

    def __init__(self, loop: ControlLoop, handle: Any, source: str = "api") -> None:
        self._loop = loop
        self._handle = handle
        self._source = source

    def __getattr__(self, name: str) -> Any:
        if name in TASK_METHODS and hasattr(self._handle, name):
            task = self._handle.name

            def call(*args: Any, **kwargs: Any) -> Any:
                command = command_from_call(task, name, *args, source=self._source, **kwargs)
                result = self._loop.execute(command)
                if isinstance(result, Future):  # planned outside the tick: wait for the plan
                    self._loop.controller.wait_until(result.done, PLAN_WAIT)
                    return result.result(timeout=0)
                return result

            return call
        return getattr(self._handle, name)
