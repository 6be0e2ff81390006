"""A status table of every task, from one snapshot (so the rows are consistent)."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich import box
from rich.table import Table

from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot
from cartesio_cli.stack.registry import Reference


def _position(task: TaskSnapshot) -> str:
    if task.pose is None:
        return "-"
    return " ".join(f"{v:+.3f}" for v in task.pose.translation)


def _error(task: TaskSnapshot) -> str:
    if task.error.size == 0:
        return "-"
    if task.reference_kind in (Reference.POSE, Reference.POINT) and task.pose is not None:
        return f"{np.linalg.norm(task.error[:3]) * 1e3:.2f} mm"
    return f"{np.linalg.norm(task.error):.4f}"


def status_table(snapshot: Snapshot) -> Table:
    """Task, kind, activity, mode, base link, state, position and error of every task."""
    table = Table(
        title=f"{snapshot.controller} controller, t = {snapshot.time:.2f} s, "
        f"solver {snapshot.solver_status}",
        title_justify="left",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
    )
    for column in ("task", "kind", "on", "mode", "base link", "state", "position (m)", "error"):
        table.add_column(column, justify="right" if column == "error" else "left")
    for task in snapshot.tasks.values():
        posed = task.pose is not None
        table.add_row(
            task.name,
            task.kind,
            "yes" if task.active else "[dim]no[/]",
            task.control_mode if posed else "-",
            task.base_link if posed else "-",
            "[yellow]reaching[/]" if task.state == "reaching" else task.state,
            _position(task),
            _error(task),
        )
    return table


def safety_table(report: dict[str, Any]) -> Table:
    """The safety report (:func:`cartesio_cli.runtime.safety.safety_report`) as a table:
    what acts, then the closest pairs, then the run-time obstacles."""
    status = report.get("status") or ["no safety rule acts"]
    table = Table(
        title="\n".join(status), title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False
    )
    for column in ("pair / obstacle", "distance / shape", "where (m)"):
        table.add_column(column)
    for pair in report.get("pairs", []):
        mark = "[red]held[/] " if pair.get("held") else ""
        where = " ".join(f"{v:+.3f}" for v in pair["point_a"])
        table.add_row(f"{pair['a']} – {pair['b']}", f"{mark}{pair['distance'] * 1e3:.1f} mm", where)
    for obstacle in report.get("obstacles", []):
        where = " ".join(f"{v:+.3f}" for v in obstacle["pose"][:3])
        table.add_row(obstacle["name"], obstacle["type"], where)
    return table
