"""TF of the robot's links (prefix ``ci/``): moving joints on ``/tf``, fixed ones on ``/tf_static``.

The tree follows the URDF: each link's parent is the nearest link up its kinematic chain
(``ci/world`` for the root). An edge whose two links hang on the same Pinocchio joint never
moves (fixed joints, locked joints, the root of a fixed-base robot): it is published once,
latched, on ``/tf_static``; the others at the configured rate on ``/tf``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from cartesio_cli.robot.model import RobotModel
from cartesio_cli.ros.names import TF_PREFIX, WORLD_FRAME, tf_frame


@dataclass(frozen=True)
class TfEdge:
    """One parent -> child link transform."""

    parent: str
    child: str
    static: bool


def _parent_links(model: pin.Model) -> dict[int, int]:
    """Link frame id -> parent link frame id (0: the world).

    Walks ``parentFrame`` up to the nearest link. Frames of joints locked by a model
    reduction may point at themselves; then the parent is the closest earlier link on the
    same joint whose own chain is intact (the link the locked joint hangs on).
    """
    parents: dict[int, int] = {}
    broken: set[int] = set()
    for fid, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY:
            continue
        seen = {fid}
        parent = frame.parentFrame
        while parent != 0 and model.frames[parent].type != pin.FrameType.BODY:
            step = model.frames[parent].parentFrame
            if step in seen or step == parent:
                broken.add(fid)
                earlier = [
                    i
                    for i in range(fid - 1, 0, -1)
                    if model.frames[i].type == pin.FrameType.BODY
                    and model.frames[i].parentJoint == frame.parentJoint
                    and i not in broken
                ]
                parent = earlier[0] if earlier else 0
                break
            seen.add(parent)
            parent = step
        parents[fid] = parent
    return parents


class TfTree:
    """The links of a robot as TF edges, and the messages that publish them.

    Poses come from the configuration ``q`` with a private Pinocchio ``Data`` (one forward
    kinematics pass, off the control thread); the moving message is allocated once and only
    its numbers change between publications (``publish`` serialises it synchronously).
    """

    def __init__(self, robot: RobotModel, prefix: str = TF_PREFIX) -> None:
        self.prefix = prefix
        self.model = robot.model
        self.data = self.model.createData()
        edges: list[TfEdge] = []
        ids: list[tuple[int, int]] = []
        for fid, parent in _parent_links(self.model).items():
            frame = self.model.frames[fid]
            parent_name = WORLD_FRAME if parent == 0 else self.model.frames[parent].name
            parent_joint = 0 if parent == 0 else self.model.frames[parent].parentJoint
            edges.append(TfEdge(parent_name, frame.name, frame.parentJoint == parent_joint))
            ids.append((parent, fid))
        self.edges = tuple(edges)
        self._ids = {e: i for e, i in zip(edges, ids, strict=True)}
        self.static_edges = tuple(e for e in edges if e.static)
        self.moving_edges = tuple(e for e in edges if not e.static)
        self._moving = TFMessage(transforms=[self._empty(e) for e in self.moving_edges])

    def _empty(self, edge: TfEdge) -> TransformStamped:
        msg = TransformStamped()
        msg.header.frame_id = tf_frame(edge.parent, self.prefix)
        msg.child_frame_id = tf_frame(edge.child, self.prefix)
        return msg

    def _fill(self, msg: TransformStamped, edge: TfEdge, stamp: Time) -> None:
        parent, child = self._ids[edge]
        oMf = self.data.oMf
        relative = oMf[child] if parent == 0 else oMf[parent].actInv(oMf[child])
        q = pin.Quaternion(relative.rotation)
        p = relative.translation
        msg.header.stamp = stamp
        t = msg.transform.translation
        t.x, t.y, t.z = float(p[0]), float(p[1]), float(p[2])
        r = msg.transform.rotation
        r.x, r.y, r.z, r.w = float(q.x), float(q.y), float(q.z), float(q.w)

    def _kinematics(self, q: np.ndarray) -> None:
        pin.framesForwardKinematics(self.model, self.data, q)

    def static_message(self, q: np.ndarray, stamp: Time) -> TFMessage:
        """Every fixed edge (they never change; published once, latched)."""
        self._kinematics(q)
        out = TFMessage(transforms=[self._empty(e) for e in self.static_edges])
        for msg, edge in zip(out.transforms, self.static_edges, strict=True):
            self._fill(msg, edge, stamp)
        return out

    def moving_message(self, q: np.ndarray, stamp: Time) -> TFMessage:
        """Every moving edge at configuration ``q`` (the same message object each call)."""
        self._kinematics(q)
        for msg, edge in zip(self._moving.transforms, self.moving_edges, strict=True):
            self._fill(msg, edge, stamp)
        return self._moving
