"""Where a session's robot comes from: a robot file, or a bare URDF (+ SRDF)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.config import RobotConfig

if TYPE_CHECKING:  # only read: the stack's `robot:` and where the stack came from
    from cartesio_cli.stack.problem import Problem


@dataclass
class RobotSource:
    """Where the robot comes from: a robot file, or a bare URDF (+ SRDF)."""

    robot_file: Path | None = None
    urdf: str | None = None
    srdf: str | None = None
    floating_base: bool = False
    home: str | None = None

    def config(self, problem: Problem | None = None) -> RobotConfig:
        """The robot configuration, falling back to the stack's ``robot:`` key."""
        if self.urdf is not None:
            data: dict[str, object] = {"urdf": self.urdf, "floating_base": self.floating_base}
            if self.srdf is not None:
                data["srdf"] = self.srdf
            if self.home is not None:
                data["home"] = self.home
            return RobotConfig.from_dict(data, base_dir=Path.cwd())
        path = self.robot_file or (problem.robot if problem is not None else None)
        if path is None:
            where = problem.source if problem is not None else None
            raise CartesioError(
                "no robot given: add 'robot: <robot file>' to the stack, or pass --robot FILE "
                "or --urdf FILE [--srdf FILE] [--floating-base]",
                file=where,
            )
        return RobotConfig.load(path)
