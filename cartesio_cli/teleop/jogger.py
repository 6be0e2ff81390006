"""The teleoperation state: which task is jogged, how fast, and sending its twists.

A jog is a velocity reference in the task's base link. The controller lets each one expire
after its velocity time-to-live, so the robot stops by itself when commands stop coming —
a key released, a crashed client — with no "stop" message needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cartesio_cli.client.streaming import velocity_sender
from cartesio_cli.errors import CartesioError
from cartesio_cli.stack.registry import reference_of
from cartesio_cli.teleop.keymap import ANGULAR_RATIO, SPEEDS, speed_step, twist


class Jogger:
    """Jogs one task at a time of a client's controller.

    Selecting a task in position mode switches it to velocity mode; releasing it (another
    task selected, or :meth:`close`) waits for it to come to rest and switches it back.
    """

    def __init__(self, client: Any, tasks: Sequence[str] | None = None, speed: float = 0.05):
        self.client = client
        names = list(tasks) if tasks else client.get_task_list()
        kinds = {n: client.get_task(n).kind for n in names}
        self.tasks = [n for n in names if reference_of(kinds[n]).moves_in_space]
        if not self.tasks:
            raise CartesioError(
                "no task to jog: teleoperation moves Cartesian, Com and Gaze tasks "
                f"(have {', '.join(f'{n} ({k})' for n, k in kinds.items())})"
            )
        self.speed_index = speed_step(speed)
        self.index = -1
        self.message = ""
        self.last_command_time: float | None = None
        self._switched: str | None = None  # the mode to restore on release

    # ------------------------------------------------------------------ selection
    @property
    def task(self) -> str:
        """The task being jogged."""
        return self.tasks[self.index]

    @property
    def proxy(self) -> Any:
        """The proxy of the task being jogged."""
        return self.client.get_task(self.task)

    def select(self, index: int) -> None:
        """Jog ``tasks[index]`` from now on (modulo the number of tasks)."""
        index %= len(self.tasks)
        if index == self.index:
            return
        self.release()
        self.index = index
        mode = self.proxy.get_control_mode()
        self.message = f"jogging {self.task}"
        if mode == "position":
            self.proxy.set_control_mode("velocity")
            self._switched = "position"
        elif mode == "disabled":
            self.message = f"{self.task} is disabled: activate it to jog it"

    def select_name(self, name: str) -> None:
        """Jog the task called ``name``."""
        if name not in self.tasks:
            raise CartesioError(
                f"cannot jog '{name}' (joggable tasks: {', '.join(self.tasks)})", task=name
            )
        self.select(self.tasks.index(name))

    def release(self) -> None:
        """Let the current task come to rest and give it back its previous mode."""
        if self.index < 0 or self._switched is None:
            return
        proxy = self.proxy
        proxy.wait_reach(1.0)
        if proxy.get_control_mode() == "velocity":
            proxy.set_control_mode(self._switched)
        self._switched = None

    # ------------------------------------------------------------------ speed
    @property
    def linear_speed(self) -> float:
        """Linear jog speed (m/s)."""
        return SPEEDS[self.speed_index]

    @property
    def angular_speed(self) -> float:
        """Angular jog speed (rad/s)."""
        return self.linear_speed * ANGULAR_RATIO

    def faster(self) -> None:
        """One speed step up."""
        self.speed_index = min(self.speed_index + 1, len(SPEEDS) - 1)

    def slower(self) -> None:
        """One speed step down."""
        self.speed_index = max(self.speed_index - 1, 0)

    # ------------------------------------------------------------------ motion
    def command(self, direction: np.ndarray) -> None:
        """Send one twist (``direction`` scaled by the speeds); it lives one velocity TTL."""
        try:
            velocity_sender(self.proxy)(twist(direction, self.linear_speed).tolist())
        except CartesioError as exc:
            self.message = exc.format()
            return
        self.last_command_time = float(self.client.get_state().time)

    def stop(self) -> None:
        """Brake now."""
        try:
            self.proxy.abort()
        except CartesioError as exc:
            self.message = exc.format()

    def close(self) -> None:
        """Release the task (restoring its mode)."""
        try:
            self.release()
        except CartesioError as exc:
            self.message = exc.format()
