"""Real-time loop timing of the G1 hand-over stack on MuJoCo (the CartesI/O paper's Fig. 2).

Two modes, each run ``--runs`` times in alternation (alone, behaviour, alone, ...) so that a
change of machine speed hits both:

* ``alone``: the stack in a :class:`RealtimeRunner` for the behaviour's length, no client;
* ``behaviour``: the same, driven by ``behaviors/handover.py`` from a thread of this process
  (what ``cartesio behave behaviors/handover.py --realtime`` does).

Reported per mode (medians over the runs): mean period, period jitter RMS, controller
compute p50/p99 and the share of ticks whose whole tick overran the period, then the
behaviour/alone ratios.

Run:  .venv/bin/python bench/bench_loop_timing.py [--rate 500] [--runs 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from cartesio_cli.behave import load_behaviour, run_behaviour
from cartesio_cli.behave.launch import open_session, open_threaded
from cartesio_cli.runtime.runner import TimingSummary

ROOT = Path(__file__).resolve().parents[1]
BEHAVIOUR = ROOT / "behaviors" / "handover.py"
console = Console(width=140)


def run_once(rate: float, duration: float, with_behaviour: bool) -> TimingSummary:
    """One real-time run; returns the runner's timing summary."""
    cls = load_behaviour(BEHAVIOUR)
    session, _ = open_session(cls, BEHAVIOUR, "mujoco", rate)
    runner, robot = open_threaded(session, cls, BEHAVIOUR)  # what `behave --realtime` runs
    runner.start()
    try:
        if with_behaviour:
            result = run_behaviour(cls(), robot)
            if not result.success:
                raise SystemExit(f"the behaviour failed: {result.message}")
        else:
            time.sleep(duration)
    finally:
        runner.stop()
        session.close()
    if runner.error is not None:
        raise SystemExit(f"the loop stopped: {runner.error}")
    return runner.timing.summary()


def figures(t: TimingSummary) -> dict[str, float]:
    return {
        "period_ms": t.period_mean * 1e3,
        "jitter_rms_ms": t.jitter_rms * 1e3,
        "compute_p50_ms": t.compute_p50 * 1e3,
        "compute_p99_ms": t.compute_p99 * 1e3,
        "overrun_share": t.overruns / max(t.ticks, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=500.0, help="loop rate [Hz]")
    parser.add_argument("--runs", type=int, default=3, help="runs per mode")
    parser.add_argument("--duration", type=float, default=15.0, help="'alone' run length [s]")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    results: dict[str, list[dict[str, float]]] = {"alone": [], "behaviour": []}
    for k in range(args.runs):
        for mode in ("alone", "behaviour"):
            summary = run_once(args.rate, args.duration, mode == "behaviour")
            results[mode].append(figures(summary))
            console.print(f"run {k + 1} {mode}: {results[mode][-1]}")
    medians = {
        m: {key: float(np.median([r[key] for r in rs])) for key in rs[0]}
        for m, rs in results.items()
    }
    table = Table(title=f"G1 hand-over stack, MuJoCo, threaded at {args.rate:g} Hz (medians)")
    table.add_column("mode")
    for key in medians["alone"]:
        table.add_column(key, justify="right")
    for mode, values in medians.items():
        table.add_row(mode, *(f"{v:.3f}" for v in values.values()))
    ratio = {k: medians["behaviour"][k] / max(medians["alone"][k], 1e-12) for k in medians["alone"]}
    table.add_row("behaviour / alone", *(f"{v:.2f}×" for v in ratio.values()))
    console.print(table)
    if args.json:
        args.json.write_text(
            json.dumps({"runs": results, "medians": medians, "ratio": ratio}, indent=2)
        )


if __name__ == "__main__":
    main()
