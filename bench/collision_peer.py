"""mink's collision avoidance on the scene of ``bench_ik.py --collision`` (issue #17).

The robot for mink is the ``MjModel`` of the MuJoCo backend's
:func:`~cartesio_cli.backends.mujoco_scene.build_scene` (the robot file's ``mujoco:``
options) with self-collision on and one of the :data:`GEOMETRIES`. The geom pairs are
cartesio's link pairs: every collision geom of one link against every one of the other
(:func:`geom_pairs`; mink drops the welded and parent-child ones itself). Per tick, on the
same configurations as cartesio's rows, mink's
``CollisionAvoidanceLimit.compute_qp_inequalities`` (narrow phase ``mj_geomDistance``, one
row per pair within the detection distance) is timed after ``configuration.update``, and
so is ``mink.solve_ik`` (daqp) with the tasks and limits of cartesio's stack (the four
wheels held, posture, joint and velocity limits) with and without the collision limit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mink
import mujoco
import numpy as np

from cartesio_cli.backends.mujoco_options import MujocoOptions
from cartesio_cli.backends.mujoco_scene import build_scene

#: name -> (what the table says, the ``mujoco.collision`` option; None: the robot file's).
#: CENTAURO's file makes boxes fitted to the meshes, but keeps the wrist balls and wheels as
#: meshes; the capsule variant keeps them too (MuJoCo cannot fit a capsule to the nearly
#: round ball mesh). The wheels are cylinders in all three (the file's ``wheel_radius``).
GEOMETRIES: dict[str, tuple[str, dict[str, Any] | None]] = {
    "mesh": ("meshes", {"default": "mesh"}),
    "boxes": ("file boxes", None),
    "capsules": (
        "MJ capsules",
        {
            "default": "primitive",
            "primitive_shape": "capsule",
            "links": [{"links": ["wheel_[1-4]", "ball[12]"], "mode": "mesh"}],
        },
    ),
}
SOLVER = "daqp"


def scene(
    urdf: Path, floating_base: bool, mujoco_options: dict[str, Any], geometry: str
) -> mujoco.MjModel:
    """The backend's model of the robot with ``geometry``'s collision geoms, self-collision on."""
    collision = GEOMETRIES[geometry][1]
    if collision is None:
        own = mujoco_options.get("collision", "mesh")
        collision = {"default": own} if isinstance(own, str) else dict(own)
    collision = {**collision, "self_collision": True}
    options = MujocoOptions.from_dict({**mujoco_options, "collision": collision})
    return build_scene(urdf, floating_base, {}, options)


def _collision_geoms(model: mujoco.MjModel, body: str) -> list[int]:
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if b < 0:
        raise ValueError(f"no body '{body}' in the MuJoCo model")
    geoms = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == b and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]
    if not geoms:
        raise ValueError(f"body '{body}' has no collision geom")
    return geoms


def geom_pairs(
    model: mujoco.MjModel, link_pairs: Sequence[tuple[str, str]]
) -> list[tuple[list[int], list[int]]]:
    """mink's ``geom_pairs`` for cartesio's link pairs (a link is the body of its name)."""
    return [(_collision_geoms(model, a), _collision_geoms(model, b)) for a, b in link_pairs]


def geometry_types(model: mujoco.MjModel, pairs: Sequence[tuple[int, int]]) -> dict[str, int]:
    """How many geoms of each type the pairs use (``{"mesh": 30, "box": 2}``)."""
    used = sorted({g for pair in pairs for g in pair})
    counts: dict[str, int] = {}
    for g in used:
        name = mujoco.mjtGeom(model.geom_type[g]).name.removeprefix("mjGEOM_").lower()
        counts[name] = counts.get(name, 0) + 1
    return counts


def pair_distances(
    model: mujoco.MjModel, pairs: Sequence[tuple[int, int]], qpos: np.ndarray, far: float
) -> np.ndarray:
    """The distance of every geom pair at ``qpos`` (``far`` for pairs beyond it)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    fromto = np.empty(6)
    return np.array([mujoco.mj_geomDistance(model, data, a, b, far, fromto) for a, b in pairs])


def influence_for(
    model: mujoco.MjModel, pairs: Sequence[tuple[int, int]], motion: Sequence[np.ndarray], k: int
) -> float:
    """The detection distance with ``k`` pairs inside it at the median configuration of
    ``motion``: per configuration the midpoint of the k-th and (k+1)-th smallest distance,
    median over the configurations."""
    cuts = []
    for qpos in motion:
        d = np.sort(pair_distances(model, pairs, qpos, 2.0))
        cuts.append(0.5 * (d[k - 1] + d[k]))
    return float(np.median(cuts))


class MinkCollisionRow:
    """mink on one geometry and detection distance along ``motion`` (qpos per tick):
    ``tick(i)`` times the limit and the IK step with it; ``collision=False``: the IK step
    without it (the reference row)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        motion: np.ndarray,
        link_pairs: Sequence[tuple[str, str]],
        safety: float,
        influence: float,
        gain: float,
        velocities: dict[str, float],
        dt: float,
        damping: float,
        collision: bool = True,
    ) -> None:
        self.model, self.motion, self.dt, self.damping = model, motion, dt, damping
        self.influence = influence
        self.configuration = mink.Configuration(model, motion[0])
        held = [mink.FrameTask(f"contact_{i}", "body", 1.0, 1.0, gain=0.1) for i in range(1, 5)]
        posture = mink.PostureTask(model, cost=1.0, gain=0.01)
        for task in (*held, posture):
            task.set_target_from_configuration(self.configuration)
        self.tasks = [*held, posture]
        self.limits: list[Any] = [
            mink.ConfigurationLimit(model, gain=0.5),
            mink.VelocityLimit(model, velocities),
        ]
        self.collision: mink.CollisionAvoidanceLimit | None = None
        if collision:
            self.collision = mink.CollisionAvoidanceLimit(
                model,
                geom_pairs(model, link_pairs),
                gain=gain,
                minimum_distance_from_collisions=safety,
                collision_detection_distance=influence,
            )
            self.limits.append(self.collision)
        self.reset()

    def reset(self) -> None:
        self.constraint: list[float] = []
        self.solve: list[float] = []
        self.active: list[int] = []
        self.narrow: list[int] = []

    @property
    def pairs_checked(self) -> int:
        return 0 if self.collision is None else len(self.collision.geom_id_pairs)

    def tick(self, i: int) -> None:
        conf = self.configuration
        conf.update(self.motion[i])
        if self.collision is not None:
            start = time.perf_counter()
            rows = self.collision.compute_qp_inequalities(conf, self.dt)
            self.constraint.append(time.perf_counter() - start)
            assert rows.h is not None
            self.active.append(int(np.count_nonzero(np.isfinite(rows.h))))
            # the pairs its broadphase passed to mj_geomDistance (a private method: not timed)
            self.narrow.append(len(self.collision._broadphase_survivors(conf.data)))
        start = time.perf_counter()
        mink.solve_ik(conf, self.tasks, self.dt, SOLVER, damping=self.damping, limits=self.limits)
        self.solve.append(time.perf_counter() - start)
