"""The ``home`` state of a compiled MuJoCo scene: keyframe, floor placement, joint addresses.

:func:`place_home` fills the ``home`` keyframe of a model built by
:func:`cartesio_cli.backends.mujoco_scene.build_scene` and, for a floating base, lifts the
root so that the lowest robot collision point touches the floor (z = 0). :func:`home_state`
and :func:`home_ctrl` read that keyframe back, with overrides.

Joint order can differ from Pinocchio's: always map by name with :func:`joint_address_map`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

__all__ = [
    "FREE_JOINT_NAME",
    "HOME_KEY",
    "home_ctrl",
    "home_state",
    "joint_address_map",
    "place_home",
]

FREE_JOINT_NAME = "floating_base"
"""Name of the free joint added at the root link of floating-base robots."""

HOME_KEY = "home"
"""Name of the keyframe holding the home posture (qpos) and the matching ctrl."""

# Contact bits of the floor and the scene objects (the scene sets them on its geoms): a robot
# geom can touch the floor when its bits meet these.
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
# Geom groups: visual meshes, and geoms the viewer does not draw (collision-only, parked).
VISUAL_GROUP, HIDDEN_COLLISION_GROUP = 1, 3


def _geom_lowest_z(model: Any, data: Any, gid: int) -> float | None:
    """Exact lowest world z of a geom (None for planes / height fields / SDFs)."""
    kind, size = int(model.geom_type[gid]), model.geom_size[gid]
    rz = data.geom_xmat[gid].reshape(3, 3)[2]
    cz = float(data.geom_xpos[gid][2])
    geom = mujoco.mjtGeom
    if kind == geom.mjGEOM_SPHERE:
        return cz - size[0]
    if kind == geom.mjGEOM_CAPSULE:
        return cz - abs(rz[2]) * size[1] - size[0]
    if kind == geom.mjGEOM_CYLINDER:
        return cz - abs(rz[2]) * size[1] - size[0] * math.sqrt(max(0.0, 1.0 - rz[2] ** 2))
    if kind == geom.mjGEOM_BOX:
        return cz - float(np.abs(rz) @ size)
    if kind == geom.mjGEOM_ELLIPSOID:
        return cz - float(np.linalg.norm(rz * size))
    if kind == geom.mjGEOM_MESH:
        mid = int(model.geom_dataid[gid])
        start, count = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        return cz + float(np.min(model.mesh_vert[start : start + count] @ rz))
    return None


def _lowest_robot_point(model: Any, data: Any, root_body: int) -> float | None:
    """Lowest z among the robot geoms that can touch the floor."""
    lows = []
    for gid in range(model.ngeom):
        body = int(model.geom_bodyid[gid])
        if body == 0 or int(model.body_rootid[body]) != root_body:
            continue
        touches = (model.geom_contype[gid] & WORLD_CONAFFINITY) or (
            model.geom_conaffinity[gid] & WORLD_CONTYPE
        )
        low = _geom_lowest_z(model, data, gid) if touches else None
        if low is not None:
            lows.append(low)
    return min(lows) if lows else None


def _set_joint_values(model: Any, qpos: np.ndarray, values: Mapping[str, float]) -> None:
    for name, value in values.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"home posture: unknown joint '{name}'")
        if model.jnt_type[jid] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            raise ValueError(f"home posture: joint '{name}' is not a 1-dof joint")
        qpos[model.jnt_qposadr[jid]] = value


def _home_ctrl_from_qpos(model: Any, qpos: np.ndarray) -> np.ndarray:
    """Position actuators track ``qpos``; velocity actuators (wheels) get zero speed."""
    ctrl = np.zeros(model.nu)
    for aid in range(model.nu):
        is_position = model.actuator_biasprm[aid, 1] != 0
        if model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_JOINT and is_position:
            jid = int(model.actuator_trnid[aid, 0])
            ctrl[aid] = qpos[model.jnt_qposadr[jid]]
    return ctrl


def _free_joint_id(model: Any) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, FREE_JOINT_NAME))


def _ground_height(model: Any, qpos: np.ndarray, free_joint: int) -> float:
    """Root height that puts the lowest robot collision point on the floor (z = 0)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    root = int(model.body_rootid[model.jnt_bodyid[free_joint]])
    lowest = _lowest_robot_point(model, data, root)
    return float(qpos[model.jnt_qposadr[free_joint] + 2]) - (0.0 if lowest is None else lowest)


def place_home(
    model: Any, home: Mapping[str, float], floating_base: bool, base_height: float | None
) -> None:
    """Fill the ``home`` keyframe and put the floating base on the floor (qpos0 too).

    ``home`` maps joint names to positions (others stay at ``qpos0``); a floating base stands
    at ``base_height`` (root link z) if given, else with its lowest collision point at z = 0.
    """
    qpos = model.qpos0.copy()
    _set_joint_values(model, qpos, home)
    if floating_base:
        free_joint = _free_joint_id(model)
        adr = int(model.jnt_qposadr[free_joint])
        qpos[adr : adr + 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        if base_height is None:
            base_height = _ground_height(model, qpos, free_joint)
        qpos[adr + 2] = base_height
        model.qpos0[adr : adr + 7] = qpos[adr : adr + 7]
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    model.key_qpos[key] = qpos
    model.key_ctrl[key] = _home_ctrl_from_qpos(model, qpos)


def joint_address_map(model: Any) -> dict[str, tuple[int, int]]:
    """Map every joint name to ``(qpos address, dof address)`` in ``model``."""
    return {
        model.joint(j).name: (int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]))
        for j in range(model.njnt)
    }


def home_state(
    model: Any,
    home: Mapping[str, float] | None = None,
    base_pos: Sequence[float] | None = None,
    base_quat: Sequence[float] | None = None,
) -> np.ndarray:
    """qpos of the ``home`` keyframe, optionally overriding joints and the base pose.

    ``base_quat`` is w-first (MuJoCo order).
    """
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    qpos = (model.key_qpos[key] if key >= 0 else model.qpos0).copy()
    if home:
        _set_joint_values(model, qpos, home)
    jid = _free_joint_id(model)
    if jid >= 0:
        adr = int(model.jnt_qposadr[jid])
        if base_pos is not None:
            qpos[adr : adr + 3] = base_pos
        if base_quat is not None:
            qpos[adr + 3 : adr + 7] = np.asarray(base_quat) / np.linalg.norm(base_quat)
    return qpos


def home_ctrl(model: Any, qpos: np.ndarray | None = None) -> np.ndarray:
    """ctrl holding ``qpos`` (default: the home keyframe): joint targets, zero wheel speed."""
    return _home_ctrl_from_qpos(model, home_state(model) if qpos is None else qpos)
