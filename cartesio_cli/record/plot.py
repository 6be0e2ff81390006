"""PNG plots of a recording (matplotlib, headless): errors, references, joints, timing.

* ``task_errors.png`` — the norm of every task's error over time (log scale);
* ``references.png`` — per pose task, reference vs actual position (x, y, z);
* ``joints.png`` — every joint's position between its limits;
* ``timing.png`` — loop period and compute time over time (like CartesI/O's Fig. 2).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cartesio_cli.errors import CartesioError  # noqa: E402
from cartesio_cli.record import topics  # noqa: E402
from cartesio_cli.record.bag import Bag, bag_files, recording_metadata  # noqa: E402
from cartesio_cli.record.series import Series, collect, position  # noqa: E402

MAX_POINTS = 1500


def _task_names(bag: Bag) -> list[str]:
    prefix, suffix = "/cartesian/", "/state"
    return sorted(
        t[len(prefix) : -len(suffix)]
        for t in bag.topics
        if t.startswith(prefix) and t.endswith(suffix) and bag.topics[t][1]
    )


def _save(fig: Any, path: Path, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _task_state(message: Any) -> list[float]:
    """‖error‖, then reference and actual positions (zeros without a pose)."""
    return [
        float(np.linalg.norm(message.error)),
        *position(message.reference),
        *position(message.pose),
    ]


def plot_task_errors(
    data: dict[str, Series], names: list[str], out: Path, title: str
) -> Path | None:
    """Norm of each task's error over time."""
    if not names:
        return None
    fig, ax = plt.subplots(figsize=(10, 5))
    for name in names:
        t, v = data[topics.task_topic(name, "state")]
        if t.size:
            ax.semilogy(t, np.maximum(v[:, 0], 1e-12), label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("‖error‖ (m, rad or joint units)")
    ax.set_title(f"task errors — {title}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return _save(fig, out / "task_errors.png")


def plot_references(data: dict[str, Series], names: list[str], out: Path) -> Path | None:
    """Reference vs actual position of every pose task."""
    if not names:
        return None
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.2 * rows), squeeze=False)
    for ax, name in zip(axes.ravel(), names, strict=False):
        t, v = data[topics.task_topic(name, "state")]
        for k, (axis, color) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
            ax.plot(t, v[:, 4 + k], color=color, label=f"{axis}")
            ax.plot(t, v[:, 1 + k], color=color, linestyle="--", label=f"{axis} ref")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("position [m]")
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    axes.ravel()[0].legend(fontsize=7, ncol=3)
    fig.suptitle("reference (dashed) vs actual (solid)")
    return _save(fig, out / "references.png")


def plot_joints(series: Series, out: Path, meta: dict[str, Any]) -> Path | None:
    """Each joint's position with its lower and upper limits."""
    t, q = series
    if not t.size:
        return None
    names = list(meta.get("joint_names", []))[: q.shape[1]] or [f"j{i}" for i in range(q.shape[1])]
    limits = meta.get("joint_limits", {})
    lower, upper = limits.get("lower", []), limits.get("upper", [])
    cols = min(6, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 1.9 * rows), squeeze=False)
    for i, (ax, name) in enumerate(zip(axes.ravel(), names, strict=False)):
        ax.plot(t, q[:, i], color="C0", linewidth=1)
        for bound in (lower, upper):
            if i < len(bound) and bound[i] is not None:
                ax.axhline(bound[i], color="C3", linewidth=0.8, linestyle="--")
        ax.set_title(name, fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    fig.suptitle("joint positions [rad] and limits (dashed)")
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.03, top=0.93, hspace=0.6, wspace=0.35)
    return _save(fig, out / "joints.png", tight=False)


def plot_timing(series: Series, out: Path, title: str) -> Path | None:
    """Period and compute time of every recorded tick."""
    t, v = series
    if not t.size:
        return None
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    top.plot(t[1:], v[1:, 0] * 1e3, ".", markersize=1.5, color="C0")
    top.axhline(v[0, 2] * 1e3, color="C3", linewidth=1, label="nominal")
    periods, nominal = v[1:, 0] * 1e3, v[0, 2] * 1e3
    if periods.size:
        jitter = float(np.sqrt(np.mean((periods - nominal) ** 2)))
        top.set_title(
            f"period: mean {periods.mean():.3f} ms, jitter RMS {jitter:.3f} ms", fontsize=9
        )
    top.set_ylabel("period [ms]")
    top.legend(fontsize=8)
    bottom.plot(t, v[:, 1] * 1e3, ".", markersize=1.5, color="C1")
    bottom.axhline(v[0, 2] * 1e3, color="C3", linewidth=1)
    p50, p99 = np.percentile(v[:, 1] * 1e3, [50, 99])
    bottom.set_title(f"controller compute: median {p50:.3f} ms, p99 {p99:.3f} ms", fontsize=9)
    bottom.set_ylabel("compute [ms]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"loop timing — {title}")
    return _save(fig, out / "timing.png")


def plot_bag(path: str | Path, out: str | Path | None = None) -> list[Path]:
    """Write every plot of a recording into ``out`` (default: ``<bag>/plots``)."""
    folder = bag_files(path).folder  # a clear error if it is not a recording
    target = Path(out) if out is not None else folder / "plots"
    meta = recording_metadata(folder)
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CartesioError(f"cannot create the plot folder: {exc.strerror}", file=target) from None
    with Bag(folder) as bag:
        names = _task_names(bag)
        extractors: dict[str, Any] = {topics.task_topic(n, "state"): _task_state for n in names}
        extractors[topics.JOINT_STATES] = lambda m: list(m.position)
        data = collect(bag, extractors, MAX_POINTS)
        timing_of = {topics.TIMING: lambda m: [m.period, m.compute, m.nominal_period]}
        timing = collect(bag, timing_of)[topics.TIMING]
        posed = [n for n in names if topics.task_topic(n, "current_reference") in bag.topics]
    written = [
        plot_task_errors(data, names, target, folder.name),
        plot_references(data, posed, target),
        plot_joints(data[topics.JOINT_STATES], target, meta),
        plot_timing(timing, target, folder.name),
    ]
    return [p for p in written if p is not None]
