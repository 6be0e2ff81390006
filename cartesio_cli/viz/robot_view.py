"""The robot's meshes in the page, from its URDF, posed from published configurations."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.viz.kinematics import FrameKinematics

log = logging.getLogger(__name__)


def mesh_resolver(urdf: Path) -> Any:
    """A yourdfpy filename handler: ``package://`` through :func:`resolve_uri`."""

    def handler(fname: str) -> str:
        try:
            return str(resolve_uri(fname, urdf.parent))
        except CartesioError as exc:
            log.warning("mesh not found: %s", exc.format())
            return fname

    return handler


def load_urdf(robot: RobotModel) -> Any:
    """The robot's URDF as a yourdfpy model with visual meshes."""
    try:
        import yourdfpy
    except ImportError as exc:
        raise CartesioError(f"the web page needs yourdfpy to show the robot ({exc})") from None
    urdf = Path(robot.config.urdf)
    try:
        return yourdfpy.URDF.load(
            str(urdf),
            filename_handler=mesh_resolver(urdf),
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises many kinds on a bad file
        raise CartesioError(f"cannot load the URDF for display: {exc}", file=urdf) from None


class RobotView:
    """The URDF in the viser scene under ``root``; :meth:`show` poses it."""

    def __init__(
        self, server: Any, robot: RobotModel, kinematics: FrameKinematics, root: str = "/robot"
    ) -> None:
        from viser.extras import ViserUrdf

        self.kinematics = kinematics
        self._root = server.scene.add_frame(root, show_axes=False)
        self._urdf = ViserUrdf(server, load_urdf(robot), root_node_name=root)
        names = self._urdf.get_actuated_joint_names()
        limits = self._urdf.get_actuated_joint_limits()
        self._names = list(names)
        # Joints the controller does not drive (locked fingers, ...) rest at a valid value.
        self._rest = np.array([_rest_value(limits.get(n, (None, None))) for n in names])
        self._last: np.ndarray | None = None

    @property
    def visible(self) -> bool:
        """Whether the meshes are drawn (assign to hide or show them)."""
        return bool(self._root.visible)

    @visible.setter
    def visible(self, value: bool) -> None:
        self._root.visible = bool(value)

    def show(self, q: np.ndarray) -> None:
        """Pose the meshes at configuration ``q`` (skipped when unchanged)."""
        if self._last is not None and np.array_equal(q, self._last):
            return
        self._last = np.array(q)
        known = self.kinematics.joint_positions(q)
        cfg = np.array(
            [known.get(n, rest) for n, rest in zip(self._names, self._rest, strict=True)]
        )
        self._urdf.update_cfg(cfg)
        if self.kinematics.floating_base:
            base = self.kinematics.base_pose(q)
            xyzw = pin.Quaternion(base.rotation).coeffs()
            self._root.position = tuple(base.translation)
            self._root.wxyz = (xyzw[3], xyzw[0], xyzw[1], xyzw[2])


def _rest_value(limit: tuple[float | None, float | None]) -> float:
    lo, hi = limit
    if lo is not None and hi is not None:
        return float(np.clip(0.0, lo, hi))
    return 0.0
