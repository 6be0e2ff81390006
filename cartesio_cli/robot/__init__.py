"""Robot description: robot files, SRDF, and the Pinocchio-based :class:`RobotModel`."""

from cartesio_cli.robot.config import RobotConfig
from cartesio_cli.robot.model import WORLD, RobotModel
from cartesio_cli.robot.srdf import Srdf

__all__ = ["WORLD", "RobotConfig", "RobotModel", "Srdf"]
