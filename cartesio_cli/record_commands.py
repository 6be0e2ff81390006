"""The recording commands of the ``cartesio`` CLI: replay, diff, plot, info (and recover).

Register them at the top level with :func:`register` (``cartesio replay BAG``), or mount
:data:`record_app` as a group (``cartesio record replay BAG``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from cartesio_cli.cli_options import (
    OptionalBackendOpt,
    input_path,
    number_in,
    output_path,
    stack_path,
)
from cartesio_cli.errors import CartesioError

console = Console()

BagArg = Annotated[Path, typer.Argument(help="A recording (rosbag2 folder).", parser=input_path)]
TolOpt = Annotated[
    float | None,
    typer.Option(
        "--tol",
        help="One absolute tolerance for every number (default: per quantity, see --explain).",
        parser=number_in(0, 1e6),
    ),
]
TopicTolOpt = Annotated[
    list[str] | None,
    typer.Option("--topic-tol", help="PATTERN=TOL for matching topics, e.g. '/sim/*=1e-6'."),
]
QuantityTolOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--quantity-tol", help="QUANTITY=TOL, e.g. 'velocity=1e-5' (quantities: --explain)."
    ),
]
IgnoreOpt = Annotated[
    list[str] | None,
    typer.Option("--ignore", help="Topic pattern to leave out (repeatable)."),
]
ExplainOpt = Annotated[
    bool,
    typer.Option("--explain", help="Print the tolerance of each quantity, and why."),
]


def _assignments(items: list[str] | None, flag: str) -> dict[str, float]:
    """``NAME=TOL`` items as a mapping (finite tolerances >= 0)."""
    out: dict[str, float] = {}
    for item in items or []:
        name, _, text = item.rpartition("=")
        try:
            value = float(text)
        except ValueError:
            value = -1.0
        if not name or not 0 <= value < float("inf"):
            raise CartesioError(f"{flag} expects NAME=TOL with a finite TOL >= 0, got {item!r}")
        out[name] = value
    return out


def _patterns(items: list[str] | None, flag: str) -> tuple[str, ...]:
    for item in items or []:
        if not item or not item.isprintable():
            raise CartesioError(f"{flag} expects a topic pattern such as '/cartesian/*'")
    return tuple(items or ())


def _explain(tolerances: object) -> None:
    from cartesio_cli.record.tolerance import Tolerances

    assert isinstance(tolerances, Tolerances)
    table = Table(title=f"tolerances (control period {tolerances.dt:g} s), first match wins")
    for column in ("quantity", "unit", "tolerance", "fields", "why"):
        table.add_column(column, justify="right" if column == "tolerance" else "left")
    for name, unit, value, fields, meaning in tolerances.explain():
        table.add_row(name, unit, f"{value:g}", fields, meaning)
    console.print(table)
    console.print(
        "Topics left out: /cartesio/timing (wall clock) and /cartesio/metadata; the run "
        "settings (stack, robot, rate, backend) are compared and reported separately."
    )


def _print_report(report: object) -> None:
    from cartesio_cli.record.diff import DiffReport

    assert isinstance(report, DiffReport)
    table = Table(title=f"diff {report.a} → {report.b}")
    for column in ("topic", "messages", "max |Δ|", "at field", "first beyond tol", "status"):
        table.add_column(column, justify="right" if column in ("messages", "max |Δ|") else "left")
    for t in report.topics:
        counts = f"{t.count_a}" if t.count_a == t.count_b else f"{t.count_a} / {t.count_b}"
        first = (
            f"t={t.first_time:.3f} s {t.first_field}: {t.first_a} → {t.first_b}"
            if t.first_time is not None
            else ""
        )
        if t.missing_a or t.missing_b:
            first += f" ({t.missing_b} only in A, {t.missing_a} only in B)"
        status = "[green]ok[/]" if t.ok else f"[red]beyond {t.tolerance:g}[/]"
        if t.ok and t.max_abs > 0:
            status += f" (≤ {t.max_tolerance:g})"
        table.add_row(t.topic, counts, f"{t.max_abs:.3g}", t.max_field, first, status)
    console.print(table)
    for name in report.only_in_a:
        console.print(f"[red]only in A:[/] {name}")
    for name in report.only_in_b:
        console.print(f"[red]only in B:[/] {name}")
    if report.metadata_changes:
        console.print(f"[yellow]the runs differ in:[/] {', '.join(report.metadata_changes)}")
    if report.ok:
        console.print("[green]the recordings agree within tolerance[/]")
    else:
        earliest = report.failures[0]
        when = f" from t={earliest.first_time:.3f} s" if earliest.first_time is not None else ""
        console.print(
            f"[red]{len(report.failures)} topic(s) differ; first: {earliest.topic}{when}"
            f" ({earliest.first_field})[/]"
        )


def diff(
    a: Annotated[
        Path | None, typer.Argument(help="Reference recording.", parser=input_path)
    ] = None,
    b: Annotated[
        Path | None, typer.Argument(help="Recording to compare.", parser=input_path)
    ] = None,
    tol: TolOpt = None,
    topic_tol: TopicTolOpt = None,
    quantity_tol: QuantityTolOpt = None,
    ignore: IgnoreOpt = None,
    topic: Annotated[
        list[str] | None, typer.Option("--topic", help="Only topics matching (repeatable).")
    ] = None,
    json_out: Annotated[
        Path | None,
        typer.Option("--json", help="Also write the report as JSON.", parser=output_path),
    ] = None,
    explain: ExplainOpt = False,
) -> None:
    """Compare two recordings topic by topic; exit 1 if they differ beyond tolerance."""
    from cartesio_cli.record.diff import DEFAULT_IGNORE, diff_bags, run_period
    from cartesio_cli.record.tolerance import Tolerances

    quantities = _assignments(quantity_tol, "--quantity-tol")
    try:
        tolerances = Tolerances(
            dt=run_period(a) if a is not None else 1e-3,
            uniform=tol,
            per_topic=_assignments(topic_tol, "--topic-tol"),
            per_quantity=quantities,
        )
    except ValueError as exc:
        raise CartesioError(f"--quantity-tol: {exc}") from None
    if explain:
        _explain(tolerances)
        if a is None:
            return
    if a is None or b is None:
        raise CartesioError("diff needs two recordings: cartesio diff A B (or --explain)")
    only = _patterns(topic, "--topic")
    report = diff_bags(
        a,
        b,
        tol=tol,
        topic_tol=tolerances.per_topic,
        only=only,
        ignore=(*DEFAULT_IGNORE, *_patterns(ignore, "--ignore")),
        quantity_tol=quantities,
    )
    if only and not report.topics:
        raise CartesioError(f"no topic of {a} matches --topic {' '.join(only)}")
    _gate(report, json_out)


def _gate(report: object, json_out: Path | None = None) -> None:
    """Print a diff report (and its JSON); exit 1 when the bags differ beyond tolerance."""
    from cartesio_cli.record.diff import DiffReport, report_json

    assert isinstance(report, DiffReport)
    _print_report(report)
    if json_out is not None:
        json_out.write_text(report_json(report))
    if not report.ok:
        raise typer.Exit(1)


def replay(
    bag: BagArg,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="New bag (default: BAG-replay).", parser=output_path),
    ] = None,
    stack: Annotated[
        Path | None,
        typer.Option("--stack", help="Replay against another stack file.", parser=stack_path),
    ] = None,
    backend: OptionalBackendOpt = None,
    check: Annotated[
        bool, typer.Option("--diff/--no-diff", help="Diff the replay against the recording.")
    ] = True,
    tol: TolOpt = None,
    topic_tol: TopicTolOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --out if it exists.")] = False,
) -> None:
    """Re-run a recording's commands on a fresh controller built from its metadata."""
    import shutil

    from cartesio_cli.record.diff import diff_bags
    from cartesio_cli.replay import replay as run_replay

    topic_tols = _assignments(topic_tol, "--topic-tol")  # checked before the run, diff or not
    target = out or bag.with_name(bag.name + "-replay")
    if target.exists():
        if not force:
            raise CartesioError("the replay's output exists (use --force or --out)", file=target)
        shutil.rmtree(target)
    with console.status(f"replaying {bag}..."):
        result = run_replay(bag, target, stack=stack, backend=backend)
    console.print(f"replayed {result.ticks} ticks, {result.commands} commands → {result.path}")
    if check:
        _gate(diff_bags(bag, target, tol=tol, topic_tol=topic_tols))


def plot(
    bag: BagArg,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Folder for the PNGs (default BAG/plots).", parser=output_path
        ),
    ] = None,
) -> None:
    """Write PNGs: task errors, references vs actual, joints vs limits, loop timing."""
    from cartesio_cli.record.plot import plot_bag

    with console.status(f"plotting {bag}..."):
        written = plot_bag(bag, out)
    for path in written:
        console.print(f"wrote {path}")


def info(bag: BagArg) -> None:
    """Print a recording's topics, message counts, rates, duration and run settings."""
    from cartesio_cli.record.info import bag_info, render

    console.print(render(bag_info(bag)))


def recover(bag: BagArg) -> None:
    """Make a bag whose writer was killed readable again (keeps every complete chunk)."""
    from cartesio_cli.record.bag import is_finished
    from cartesio_cli.record.bag import recover as run_recover

    if is_finished(bag):
        console.print(f"{bag} was closed properly: nothing to recover")
        return
    result = run_recover(bag)
    console.print(f"recovered {result.messages} messages up to t={result.end_time:.3f} s")


record_app = typer.Typer(help="Recordings: replay, diff, plot, info.", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    """Add ``replay``, ``diff``, ``plot``, ``info`` and ``recover`` to ``app``."""
    app.command("replay")(replay)
    app.command("diff")(diff)
    app.command("plot")(plot)
    app.command("info")(info)
    app.command("recover")(recover)


register(record_app)
