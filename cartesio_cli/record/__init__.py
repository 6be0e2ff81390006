"""Recording runs to ROS 2 bags (rosbag2, MCAP or sqlite3), diff, plot and info.

``attach_recorder(session, path)`` records a run; :mod:`~cartesio_cli.record.bag` reads bags
back, :mod:`~cartesio_cli.record.diff` compares two. Re-running one builds a session, so it
is above the session (:mod:`cartesio_cli.replay`), and so are the commands
(:mod:`cartesio_cli.record_commands`). The names below are imported lazily (the writer
process stays light).
"""

from __future__ import annotations

from cartesio_cli.lazy import lazy_exports

__all__, __getattr__ = lazy_exports(
    __name__,
    {
        "cartesio_cli.record.recorder": (
            "Recorder",
            "RecorderStats",
            "attach_recorder",
            "default_bag_path",
        )
    },
)
