"""Poses as the REPL shows them, and the many ways a user may type one."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError


@dataclass(frozen=True)
class Pose:
    """A pose in a frame, printed on one line (``xyz`` in m, ``rpy`` in rad).

    ``se3`` is the ``pinocchio.SE3``; ``xyz``, ``rpy``, ``quat`` (x, y, z, w) and ``matrix``
    are views of it.
    """

    se3: pin.SE3
    frame: str = "world"
    position_only: bool = False

    @property
    def xyz(self) -> np.ndarray:
        """Position (m)."""
        return np.array(self.se3.translation)

    @property
    def rpy(self) -> np.ndarray:
        """Roll, pitch, yaw (rad)."""
        return np.array(pin.rpy.matrixToRpy(self.se3.rotation))

    @property
    def quat(self) -> np.ndarray:
        """Unit quaternion ``[x, y, z, w]``."""
        return np.array(pin.Quaternion(self.se3.rotation).coeffs())

    @property
    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix."""
        return np.array(self.se3.homogeneous)

    def __repr__(self) -> str:
        xyz = ", ".join(f"{v:+.4f}" for v in self.xyz)
        if self.position_only:
            return f"Pose(xyz=[{xyz}] in {self.frame})"
        rpy = ", ".join(f"{v:+.4f}" for v in self.rpy)
        return f"Pose(xyz=[{xyz}], rpy=[{rpy}] in {self.frame})"


def as_se3(value: Any, current: pin.SE3, task: str) -> pin.SE3:
    """A pose from what a user typed: a :class:`Pose`, an SE3, a 4x4 matrix, ``[x, y, z]``,
    ``[x, y, z, roll, pitch, yaw]`` or ``[x, y, z, qx, qy, qz, qw]``.

    Missing orientation keeps ``current``'s.
    """
    if isinstance(value, Pose):
        return value.se3.copy()
    if isinstance(value, pin.SE3):
        return value.copy()
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise CartesioError(f"cannot read a pose from {value!r}", task=task) from None
    if array.shape == (4, 4):
        return pin.SE3(array[:3, :3], array[:3, 3])
    if array.shape == (3,):
        return pin.SE3(current.rotation, array)
    if array.shape == (6,):
        return pin.SE3(pin.rpy.rpyToMatrix(array[3:]), array[:3])
    if array.shape == (7,):
        quat = pin.Quaternion(array[6], array[3], array[4], array[5])
        if abs(quat.norm() - 1.0) > 1e-3:
            raise CartesioError(f"quaternion {array[3:].tolist()} is not unit", task=task)
        return pin.SE3(quat.normalized().matrix(), array[:3])
    raise CartesioError(
        "a pose is a Pose, a pinocchio.SE3, a 4x4 matrix, [x, y, z], [x, y, z, r, p, y] "
        f"or [x, y, z, qx, qy, qz, qw]; got shape {array.shape}",
        task=task,
    )


def offset_pose(
    reference: pin.SE3, delta_xyz: Sequence[float], delta_rpy: Sequence[float], local: bool
) -> pin.SE3:
    """``reference`` moved by a translation and a rotation (roll, pitch, yaw).

    In the base link's axes by default (rotation about the reference's own origin); with
    ``local``, in the axes of the moving frame itself.
    """
    dp = np.asarray(delta_xyz, dtype=float)
    dr = pin.rpy.rpyToMatrix(np.asarray(delta_rpy, dtype=float))
    if local:
        return pin.SE3(reference.rotation @ dr, reference.translation + reference.rotation @ dp)
    return pin.SE3(dr @ reference.rotation, reference.translation + dp)


def absolute_pose(
    reference: pin.SE3,
    x: float | None,
    y: float | None,
    z: float | None,
    rpy: Sequence[float] | None,
    quat: Sequence[float] | None,
    task: str,
) -> pin.SE3:
    """``reference`` with the given coordinates replaced (the rest kept)."""
    position = np.array(reference.translation)
    for axis, value in enumerate((x, y, z)):
        if value is not None:
            position[axis] = float(value)
    rotation = np.array(reference.rotation)
    if rpy is not None and quat is not None:
        raise CartesioError("give rpy or quat, not both", task=task)
    if rpy is not None:
        rotation = pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float).reshape(3))
    if quat is not None:
        rotation = rules.rotation_of(rules.quaternion(quat, "quaternion", task=task))
    return pin.SE3(rotation, position)
