"""CartesianInterface implementations, found by name (entry points `cartesio.controllers`)."""

from cartesio_cli.controllers.ik import IkController

__all__ = ["IkController"]
