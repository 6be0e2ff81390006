"""World poses of the robot's frames for a published configuration.

The web page places markers in the world, but task poses are published in their base link,
so it needs ``world_T_base`` at the snapshot's configuration. It computes it with its own
``pinocchio.Data`` on the (read-only) model, never touching the control loop's.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cartesio_cli.robot.model import RobotModel

WORLD = "world"


class FrameKinematics:
    """Forward kinematics of a :class:`RobotModel`'s frames, separate from the loop's state."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.floating_base = robot.floating_base
        self.update(robot.q_home)

    def update(self, q: np.ndarray) -> None:
        """Set the configuration."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)

    def world(self, frame: str) -> pin.SE3:
        """World pose of ``frame`` (identity for ``world``)."""
        if frame == WORLD or not self.model.existFrame(frame):
            return pin.SE3.Identity()
        return self.data.oMf[self.model.getFrameId(frame)].copy()

    def links(self) -> list[str]:
        """``world`` and every link (body frame), in model order."""
        names = [WORLD]
        for frame in self.model.frames:
            if frame.type == pin.FrameType.BODY and frame.name not in names:
                names.append(frame.name)
        return names

    def joint_positions(self, q: np.ndarray) -> dict[str, float]:
        """Position of every single-coordinate joint, by name."""
        out: dict[str, float] = {}
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            if joint.nq == 1:
                out[self.model.names[jid]] = float(q[joint.idx_q])
        return out

    def base_pose(self, q: np.ndarray) -> pin.SE3:
        """The floating base's world pose (identity for a fixed base)."""
        if not self.floating_base:
            return pin.SE3.Identity()
        return pin.XYZQUATToSE3(np.asarray(q[:7], dtype=float))

    def centre(self) -> np.ndarray:
        """Mean position of the frames (where the camera looks)."""
        return np.mean([p.translation for p in self.data.oMf], axis=0)

    def extent(self) -> float:
        """Largest distance of a frame from :meth:`centre` (m), at least 0.3."""
        centre = self.centre()
        return max(0.3, float(max(np.linalg.norm(p.translation - centre) for p in self.data.oMf)))
