"""Time series out of a recording (for plots and summaries), in one pass, decimated."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from cartesio_cli.record.bag import Bag

Series = tuple[np.ndarray, np.ndarray]


def collect(
    bag: Bag,
    extractors: dict[str, Callable[[Any], Any]],
    max_points: int | None = None,
) -> dict[str, Series]:
    """Per topic: log times (s) and ``extract(message)`` stacked (one pass over the bag).

    Beyond ``max_points`` messages a topic keeps every k-th one.
    """
    strides = {}
    for topic in extractors:
        count = bag.topics.get(topic, ("", 0))[1]
        strides[topic] = max(1, math.ceil(count / max_points)) if max_points else 1
    seen = dict.fromkeys(extractors, 0)
    times: dict[str, list[float]] = {t: [] for t in extractors}
    values: dict[str, list[Any]] = {t: [] for t in extractors}
    for topic, stamp, raw in bag.raw(list(extractors)):
        index = seen[topic]
        seen[topic] = index + 1
        if index % strides[topic]:
            continue
        times[topic].append(stamp / 1e9)
        values[topic].append(extractors[topic](bag.deserialize(topic, raw)))
    out: dict[str, Series] = {}
    for topic in extractors:
        if values[topic]:
            out[topic] = (np.asarray(times[topic]), np.asarray(values[topic], dtype=float))
        else:
            out[topic] = (np.zeros(0), np.zeros((0, 0)))
    return out


def position(pose: Any) -> list[float]:
    """x, y, z of a ``geometry_msgs/Pose``."""
    return [pose.position.x, pose.position.y, pose.position.z]
