"""Robot backends: kinematic integration and MuJoCo simulation."""

from cartesio_cli.backends.base import Backend, RobotState
from cartesio_cli.backends.kinematic import KinematicBackend

__all__ = ["Backend", "KinematicBackend", "RobotState"]
