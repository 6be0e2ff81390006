"""Recording runs to ROS 2 bags (rosbag2, MCAP or sqlite3), replay, diff, plot and info.

``attach_recorder(session, path)`` records a run; :mod:`~cartesio_cli.record.bag` reads bags
back, :mod:`~cartesio_cli.record.replay` re-runs one, :mod:`~cartesio_cli.record.diff`
compares two. The names below are imported lazily (the writer process stays light).
"""

from __future__ import annotations

from cartesio_cli.lazy import lazy_getattr

_EXPORTS = {
    "Recorder": "cartesio_cli.record.recorder",
    "RecorderStats": "cartesio_cli.record.recorder",
    "attach_recorder": "cartesio_cli.record.recorder",
    "default_bag_path": "cartesio_cli.record.recorder",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_getattr(__name__, _EXPORTS)
