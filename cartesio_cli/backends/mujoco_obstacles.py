"""Run-time obstacles in MuJoCo: a fixed set of mocap slots, each one primitive geom.

A compiled ``MjModel`` cannot gain bodies, so :func:`add_obstacle_slots` gives the scene
:data:`~cartesio_cli.stack.shapes.MAX_RUNTIME_OBSTACLES` mocap bodies, parked out of the
way with collisions off. :class:`ObstacleSlots` turns a slot into an obstacle by writing
the model's per-geom fields that MuJoCo reads at every step (type, size, bounding sphere
and box, collision bits, colour) and the mocap pose: the obstacle is solid and drawn from
the next step on, and the rest of the simulation state is untouched.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from cartesio_cli.backends.mujoco_home import (
    HIDDEN_COLLISION_GROUP,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
)
from cartesio_cli.backends.mujoco_options import MujocoOptions
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import Obstacle
from cartesio_cli.stack.shapes import MAX_RUNTIME_OBSTACLES

SLOT_PREFIX = "cartesio_obstacle_slot"
#: Where a free slot waits (m): under the floor, in a hidden geom group, not colliding. Near:
#: the compiler's scene extent (the default camera's distance and clip planes) counts it.
PARKED = (0.0, 0.0, -0.5)
SHOWN_GROUP, PARKED_GROUP = 0, HIDDEN_COLLISION_GROUP
RGBA = (0.85, 0.25, 0.25, 0.45)  # translucent red: the robot stays visible through it
#: A plane (the half-space below it) is drawn and simulated as a slab this thick and wide.
PLANE_SLAB = (20.0, 20.0, 0.5)

_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "plane": mujoco.mjtGeom.mjGEOM_BOX,
}


def add_obstacle_slots(spec: Any, options: MujocoOptions) -> None:
    """Add the parked, non-colliding slot bodies to a scene being built."""
    for i in range(MAX_RUNTIME_OBSTACLES):
        body = spec.worldbody.add_body(name=f"{SLOT_PREFIX}{i}", pos=list(PARKED), mocap=True)
        body.add_geom(
            name=f"{SLOT_PREFIX}{i}_geom",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.01, 0.0, 0.0],
            rgba=[0.0, 0.0, 0.0, 0.0],
            group=PARKED_GROUP,
            contype=0,
            conaffinity=0,
            friction=list(options.contact.friction),
            solref=list(options.contact.solref),
            solimp=list(options.contact.solimp),
            condim=options.contact.condim,
        )


def _half_extents(obstacle: Obstacle) -> np.ndarray:
    """The geom's ``size`` (MuJoCo's half extents / radius, half length) and its local
    bounding-box half sizes."""
    r, half = obstacle.radius, 0.5 * obstacle.length
    if obstacle.kind == "box":
        return 0.5 * np.asarray(obstacle.size, dtype=float)
    if obstacle.kind == "plane":
        return 0.5 * np.asarray(PLANE_SLAB)
    if obstacle.kind == "sphere":
        return np.array([r, r, r])
    return np.array([r, r, half + (r if obstacle.kind == "capsule" else 0.0)])


class ObstacleSlots:
    """The slots of a compiled scene (see :func:`add_obstacle_slots`)."""

    def __init__(self, model: Any, data: Any) -> None:
        self.model, self.data = model, data
        self._bodies = [model.body(f"{SLOT_PREFIX}{i}").id for i in range(MAX_RUNTIME_OBSTACLES)]
        self._mocap = [int(model.body_mocapid[b]) for b in self._bodies]
        self._geoms = [model.geom(f"{SLOT_PREFIX}{i}_geom").id for i in range(len(self._bodies))]
        self.shown: list[Obstacle] = []

    def show(self, obstacles: Sequence[Obstacle]) -> None:
        """Simulate exactly ``obstacles`` (in slot order), park the other slots."""
        if len(obstacles) > len(self._geoms):
            raise CartesioError(f"the simulator has room for {len(self._geoms)} obstacles")
        for k, geom in enumerate(self._geoms):
            if k < len(obstacles):
                self._place(k, geom, obstacles[k])
            else:
                self._park(k, geom)
        self.shown = list(obstacles)

    def restore(self) -> None:
        """Put the shown obstacles back after a data reset (which parks every mocap body)."""
        self.show(self.shown)

    def _place(self, k: int, geom: int, obstacle: Obstacle) -> None:
        m, half = self.model, _half_extents(obstacle)
        m.geom_type[geom] = _TYPES[obstacle.kind]
        if obstacle.kind in ("capsule", "cylinder"):
            m.geom_size[geom] = (obstacle.radius, 0.5 * obstacle.length, 0.0)
        elif obstacle.kind == "sphere":
            m.geom_size[geom] = (obstacle.radius, 0.0, 0.0)
        else:
            m.geom_size[geom] = half
        m.geom_rbound[geom] = float(np.linalg.norm(half))
        m.geom_aabb[geom] = (0.0, 0.0, 0.0, *half)
        m.geom_contype[geom] = WORLD_CONTYPE
        m.geom_conaffinity[geom] = WORLD_CONAFFINITY
        m.geom_rgba[geom] = RGBA
        m.geom_group[geom] = SHOWN_GROUP
        rotation = np.asarray(obstacle.rotation, dtype=float)
        position = np.asarray(obstacle.position, dtype=float)
        if obstacle.kind == "plane":  # the slab's top face is the plane
            position = position - rotation[:, 2] * half[2]
        quat = pin.Quaternion(rotation)
        self.data.mocap_pos[self._mocap[k]] = position
        self.data.mocap_quat[self._mocap[k]] = (quat.w, quat.x, quat.y, quat.z)

    def _park(self, k: int, geom: int) -> None:
        m = self.model
        m.geom_contype[geom] = 0
        m.geom_conaffinity[geom] = 0
        m.geom_rgba[geom] = (0.0, 0.0, 0.0, 0.0)
        m.geom_group[geom] = PARKED_GROUP
        self.data.mocap_pos[self._mocap[k]] = PARKED
        self.data.mocap_quat[self._mocap[k]] = (1.0, 0.0, 0.0, 0.0)
