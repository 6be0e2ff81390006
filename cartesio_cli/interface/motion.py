"""What a moving reference is doing: one value per handle, replaced whole on every change.

A :class:`~cartesio_cli.interface.reference_handles.ReferenceHandle` is in exactly one of
these states; a command starts the next one through ``ReferenceHandle._begin`` (which cancels
a pending plan), and the per-tick update moves on when a motion ends. The task is ``online``
when holding, ``reaching`` otherwise.
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cartesio_cli.interface.trajectory import WaypointTrajectory


@dataclass(frozen=True)
class Holding:
    """At rest, the reference still. ``target``: the online target it came to rest at (sent
    again, it is ignored: a streaming client does not re-plan)."""

    target: pin.SE3 | None = None


@dataclass(frozen=True)
class Filtering:
    """The jerk-limited online filter moves the reference: to ``target``, or braking to rest
    (``None``)."""

    target: pin.SE3 | None = None


@dataclass(frozen=True)
class Planning:
    """Waiting, at rest, for a waypoint plan computed outside the tick; its motion begins at
    ``start`` (control time)."""

    plan: Future[WaypointTrajectory]
    start: float


@dataclass(frozen=True)
class Following:
    """Sampling a waypoint trajectory, ``delay`` s later than planned (a late plan)."""

    trajectory: WaypointTrajectory
    delay: float = 0.0


@dataclass(frozen=True)
class Streaming:
    """Velocity mode: the filter tracks ``twist`` (in ``frame`` axes; ``None``: the base link)
    given at control time ``since``, until it expires."""

    twist: np.ndarray
    frame: str | None
    since: float


Motion = Holding | Filtering | Planning | Following | Streaming
