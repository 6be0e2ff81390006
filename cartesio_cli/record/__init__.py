"""Recording runs to ROS 2 bags (rosbag2, MCAP or sqlite3), replay, diff, plot and info.

``attach_recorder(session, path)`` records a run; :mod:`~cartesio_cli.record.bag` reads bags
back, :mod:`~cartesio_cli.record.replay` re-runs one, :mod:`~cartesio_cli.record.diff`
compares two. The names below are imported lazily (the writer process stays light).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "Recorder": "cartesio_cli.record.recorder",
    "RecorderStats": "cartesio_cli.record.recorder",
    "attach_recorder": "cartesio_cli.record.recorder",
    "default_bag_path": "cartesio_cli.record.recorder",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'cartesio_cli.record' has no attribute {name!r}")
