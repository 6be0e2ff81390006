"""Live progress of a running behaviour on the terminal (rich): state, elapsed times."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from cartesio_cli.behave.runner import BehaviourResult, Transition

__all__ = ["BehaviourProgress", "result_table"]


class BehaviourProgress:
    """A rich ``Live`` view: current state, time in it, total control and wall time.

    Use as a context manager around the run; pass :meth:`on_state` and :meth:`on_transition`
    to :func:`~cartesio_cli.behave.runner.run_behaviour`. Every transition is also printed
    as a line, so logs (CI, pipes) show the sequence too.
    """

    def __init__(self, name: str, clock: Callable[[], float], console: Console) -> None:
        self.name = name
        self.clock = clock
        self.console = console
        self.state = "-"
        self.entered = 0.0
        self.start = clock()
        self.wall_start = time.perf_counter()
        self.done: list[Transition] = []
        self._live = Live(self, console=console, refresh_per_second=8, transient=True)

    def __enter__(self) -> BehaviourProgress:
        self._live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._live.__exit__(*exc)

    def on_state(self, state: str, now: float) -> None:
        """A state's work starts."""
        self.state, self.entered = state, now

    def on_transition(self, transition: Transition) -> None:
        """A state ended: print it."""
        self.done.append(transition)
        ok = transition.event != "aborted" and transition.message is None
        mark = "[green]✓[/]" if ok else "[red]✗[/]"
        line = (
            f"{mark} [bold]{transition.source}[/] → {transition.target} "
            f"[dim]({transition.event}, {transition.duration:.1f} s, "
            f"t = {transition.time:.1f} s)[/]"
        )
        if transition.message:
            line += f"\n    [red]{transition.message}[/]"
        self.console.print(line, highlight=False)

    def __rich__(self) -> Any:
        now = self.clock()
        wall = time.perf_counter() - self.wall_start
        elapsed = now - self.start
        speed = f", {elapsed / wall:.1f}× real time" if wall > 0.5 else ""
        status = Text.from_markup(
            f"[bold]{self.name}[/]  state [bold cyan]{self.state}[/] "
            f"for {now - self.entered:.1f} s  —  elapsed {elapsed:.1f} s control, "
            f"{wall:.1f} s wall{speed}"
        )
        return Group(status)


def result_table(result: BehaviourResult) -> Table:
    """States with their outcome and duration, and the behaviour's metrics."""
    table = Table(title=f"{result.name}: {'success' if result.success else 'FAILED'}")
    table.add_column("state")
    table.add_column("outcome")
    table.add_column("duration", justify="right")
    table.add_column("at", justify="right")
    for t in result.transitions:
        style = "red" if t.message else ""
        table.add_row(
            t.source,
            f"→ {t.target} ({t.event})",
            f"{t.duration:.1f} s",
            f"{t.time:.1f} s",
            style=style,
        )
    return table
