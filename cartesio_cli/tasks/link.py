"""Tasks on a link expressed in a base link (Cartesian, Gaze): their links and YAML keys."""

from __future__ import annotations

import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key
from cartesio_cli.tasks.base import Task


def link_keys(distal_help: str, base_help: str) -> dict[str, Key]:
    """The keys of a :class:`LinkTask`: ``distal_link`` (required) and ``base_link``
    (default ``world``), each with the meaning it has for the type."""
    return {
        "distal_link": Key(rules.name, help=distal_help),
        "base_link": Key(rules.name, "world", base_help),
    }


class LinkTask(Task):
    """A task on ``distal_link`` in ``base_link``: both named by the spec (:func:`link_keys`),
    checked against the robot, their frame ids kept for :meth:`current_pose`."""

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.distal_link: str = spec.params["distal_link"]
        self.base_link: str = spec.params["base_link"]
        self.distal_id = self.check_link("distal_link", self.distal_link)
        self.base_id = self.check_link("base_link", self.base_link)

    def current_pose(self) -> pin.SE3:
        """Pose of the distal link in the base frame for the robot's current state."""
        return self.robot.pose(self.distal_id, self.base_id)
