"""The ``--web`` page: the robot live in 3-D (viser), task markers and joint sliders."""

from cartesio_cli.viz.server import WebHandle, is_loopback, start_web

__all__ = ["WebHandle", "is_loopback", "start_web"]
