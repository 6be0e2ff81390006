"""TF of the robot's links (prefix ``ci/``): moving joints on ``/tf``, fixed ones on ``/tf_static``.

The tree itself is :class:`cartesio_cli.robot.tf_tree.LinkTree` (also what bags record);
this module turns its poses into ``tf2_msgs/TFMessage``.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.robot.tf_tree import TF_PREFIX, LinkTree


class TfTree:
    """The link tree's messages; the moving message is allocated once and refilled."""

    def __init__(self, robot: RobotModel, prefix: str = TF_PREFIX) -> None:
        self.tree = LinkTree(robot.model, prefix)
        self.edges = self.tree.edges
        self.static_edges = tuple(self.edges[i] for i in self.tree.static)
        self.moving_edges = tuple(self.edges[i] for i in self.tree.moving)
        self._moving = TFMessage(transforms=self._empty(self.tree.moving))

    def _empty(self, indices: tuple[int, ...]) -> list[TransformStamped]:
        out = []
        for parent, child in self.tree.frames(indices):
            msg = TransformStamped()
            msg.header.frame_id = parent
            msg.child_frame_id = child
            out.append(msg)
        return out

    @staticmethod
    def _fill(transforms: list[TransformStamped], poses: np.ndarray, stamp: Time) -> None:
        for msg, pose in zip(transforms, poses.tolist(), strict=True):
            msg.header.stamp = stamp
            t = msg.transform.translation
            t.x, t.y, t.z = pose[0], pose[1], pose[2]
            r = msg.transform.rotation
            r.x, r.y, r.z, r.w = pose[3], pose[4], pose[5], pose[6]

    def static_message(self, q: np.ndarray, stamp: Time) -> TFMessage:
        """Every fixed edge (they never change; published once, latched)."""
        out = TFMessage(transforms=self._empty(self.tree.static))
        self._fill(out.transforms, self.tree.poses(q, self.tree.static), stamp)
        return out

    def moving_message(self, q: np.ndarray, stamp: Time) -> TFMessage:
        """Every moving edge at configuration ``q`` (the same message object each call)."""
        self._fill(self._moving.transforms, self.tree.poses(q, self.tree.moving), stamp)
        return self._moving
