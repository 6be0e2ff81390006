"""A new task type in one module: the midpoint of two links (e.g. a box held in both hands).

Register it (``register_task_type(TASK_TYPE)``, or an entry point in your package's
``pyproject.toml``) and a stack can say::

    Carry: {type: Midpoint, first_link: arm1_8, second_link: arm2_8, lambda: 0.1}

Its reference is a point in the world, so the CartesianInterface gives it a point handle
(``set_position_reference``, waypoints, velocity references, limits), and the ROS 2 API a
``PointStamped`` reference topic, the REPL a variable and the web page a marker: nothing else
to write.
"""

from __future__ import annotations

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, Role, TaskType
from cartesio_cli.tasks.base import Task


class MidpointTask(Task):
    """The midpoint ``m = (p₁ + p₂) / 2`` of two links' origins, in the world; rows x, y, z.

    Error ``e = m_ref − m``; Jacobian ``J = (J₁ + J₂) / 2`` with ``Jᵢ`` the linear rows of
    each link's world Jacobian (the velocity of its origin).
    """

    kind = "Midpoint"
    full_size = 3

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.first_id = self.check_link("first_link", spec.params["first_link"])
        self.second_id = self.check_link("second_link", spec.params["second_link"])
        if self.first_id == self.second_id:
            raise spec.error("first_link and second_link are the same link", "second_link")
        self.reference = self.current_position()
        self.velocity_reference = self.v_ff  # the feed-forward, written by the interface

    def current_position(self) -> np.ndarray:
        """The midpoint now (world)."""
        pose = self.robot.pose
        return 0.5 * (pose(self.first_id, -1).translation + pose(self.second_id, -1).translation)

    def reset_reference(self) -> None:
        self.reference = self.current_position()
        self.velocity_reference[:] = 0.0

    def compute(self) -> None:
        jacobian = self.robot.jacobian
        self.J[:] = 0.5 * (jacobian(self.first_id, -1)[:3] + jacobian(self.second_id, -1)[:3])
        self.e[:] = self.reference - self.current_position()


TASK_TYPE = TaskType(
    name="Midpoint",
    role=Role.TASK,
    reference=Reference.POINT,
    implementation=MidpointTask,
    keys={
        "first_link": Key(rules.name, help="one link"),
        "second_link": Key(rules.name, help="the other link"),
    },
    summary="the midpoint of two links, in the world",
)
