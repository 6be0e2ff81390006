"""The robot's links as a TF tree (as robot_state_publisher would publish it), without ROS.

Each link's parent is the nearest link up its kinematic chain (the world for the root). An
edge whose two links hang on the same Pinocchio joint never moves (fixed joints, locked
joints, the root of a fixed-base robot): it is *static*; the others *move*. The ROS server
(:mod:`cartesio_cli.ros.tf`) and the recorder's writer both publish this tree, so a live
viewer and a bag opened in Foxglove show the same frames, named ``ci/<link>``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

TF_PREFIX = "ci/"
WORLD_FRAME = "world"


def tf_frame(link: str, prefix: str = TF_PREFIX) -> str:
    """The TF frame id of a link (``ci/<link>``; ``world`` -> ``ci/world``)."""
    return f"{prefix}{link}"


@dataclass(frozen=True)
class TfEdge:
    """One parent -> child link transform."""

    parent: str
    child: str
    static: bool


def parent_links(model: pin.Model) -> dict[int, int]:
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


class LinkTree:
    """The TF edges of a model, and their poses at a configuration (a private ``Data``)."""

    def __init__(self, model: pin.Model, prefix: str = TF_PREFIX) -> None:
        self.prefix = prefix
        self.model = model
        self.data = model.createData()
        edges: list[TfEdge] = []
        ids: list[tuple[int, int]] = []
        for fid, parent in parent_links(model).items():
            frame = model.frames[fid]
            parent_name = WORLD_FRAME if parent == 0 else model.frames[parent].name
            parent_joint = 0 if parent == 0 else model.frames[parent].parentJoint
            edges.append(TfEdge(parent_name, frame.name, frame.parentJoint == parent_joint))
            ids.append((parent, fid))
        self.edges = tuple(edges)
        self._ids = ids
        self.static = tuple(i for i, e in enumerate(edges) if e.static)
        self.moving = tuple(i for i, e in enumerate(edges) if not e.static)

    def frames(self, indices: tuple[int, ...]) -> list[tuple[str, str]]:
        """(parent frame id, child frame id) of the chosen edges, prefixed."""
        return [
            (
                tf_frame(self.edges[i].parent, self.prefix),
                tf_frame(self.edges[i].child, self.prefix),
            )
            for i in indices
        ]

    def poses(self, q: np.ndarray, indices: tuple[int, ...]) -> np.ndarray:
        """``(len(indices), 7)`` parent -> child poses at ``q``: position, quaternion xyzw."""
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf
        out = np.empty((len(indices), 7))
        for row, i in enumerate(indices):
            parent, child = self._ids[i]
            relative = oMf[child] if parent == 0 else oMf[parent].actInv(oMf[child])
            out[row] = pin.SE3ToXYZQUAT(relative)
        return out
