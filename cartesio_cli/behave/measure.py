"""Ground-truth measurements in a MuJoCo run, for behaviours that check physics.

Only meaningful in-process with :class:`~cartesio_cli.backends.mujoco.MujocoBackend`:
behaviours call these on ``robot.simulation`` when it is not ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

__all__ = [
    "WheelSlipMeter",
    "WheelSlipStats",
    "body_velocity",
    "contact_force",
    "grip_force",
    "tilt",
    "touching",
    "yaw",
]


def yaw(pose: pin.SE3) -> float:
    """Heading (rad) of a pose's x axis in the world's horizontal plane."""
    return math.atan2(float(pose.rotation[1, 0]), float(pose.rotation[0, 0]))


def tilt(pose: pin.SE3) -> float:
    """Angle (rad) between a pose's z axis and the world vertical."""
    return math.acos(max(-1.0, min(1.0, float(pose.rotation[2, 2]))))


def contact_force(sim: object, body_a: str, body_b: str) -> float:
    """Norm of the total contact force between two bodies (N), either order."""
    forces = sim.contact_forces()  # type: ignore[attr-defined]
    total = forces.get((body_a, body_b), np.zeros(3)) + forces.get((body_b, body_a), np.zeros(3))
    return float(np.linalg.norm(total))


def grip_force(sim: object, bodies: Iterable[str], obj: str) -> float:
    """Norm of the contact force between ``obj`` and each of ``bodies`` (a hand's collision
    bodies), summed (N)."""
    return sum(contact_force(sim, body, obj) for body in bodies)


def touching(sim: object, bodies: Iterable[str], other: str = "world") -> int:
    """How many of ``bodies`` touch ``other`` (by default the floor and the fixed objects)."""
    return len(sim.contact_bodies(other) & set(bodies))  # type: ignore[attr-defined]


def body_velocity(sim: object, body: str, frame: str = "world") -> np.ndarray:
    """Linear velocity (m/s) of a simulated body's origin relative to the body ``frame``,
    expressed in ``frame`` (``"world"``: the world), from MuJoCo's velocities."""
    model, data = sim.model, sim.data  # type: ignore[attr-defined]
    twist = np.zeros(6)

    def motion(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))
        if bid < 0:
            raise KeyError(f"no body '{name}' in the MuJoCo scene")
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, bid, twist, 0)
        return data.xpos[bid].copy(), twist[:3].copy(), twist[3:].copy()

    position, _, linear = motion(body)
    if frame == "world":
        return linear
    origin, omega, drift = motion(frame)
    rotation = sim.body_pose(frame).rotation  # type: ignore[attr-defined]
    return np.asarray(rotation.T @ (linear - drift - np.cross(omega, position - origin)))


@dataclass
class WheelSlipStats:
    """Slip of one wheel's contact point while it touches the ground."""

    lateral_max: float = 0.0  # m/s
    lateral_sum_sq: float = 0.0
    lateral_distance: float = 0.0  # m, integral of |lateral slip velocity|
    longitudinal_distance: float = 0.0  # m, integral of |rolling-direction slip velocity|
    rolled: float = 0.0  # m, integral of the wheel's rolling speed
    samples: int = 0
    spin: float = 0.0  # rad the wheel joint turned
    _last_angle: float | None = field(default=None, repr=False)

    @property
    def lateral_rms(self) -> float:
        """RMS lateral slip velocity (m/s)."""
        return math.sqrt(self.lateral_sum_sq / self.samples) if self.samples else 0.0


class WheelSlipMeter:
    """Measures every tick how the wheels' contact points slide on the floor (MuJoCo).

    The contact point is the lowest point of the wheel circle (radius ``radius``); its
    velocity is split along the wheel's rolling direction and its axis projected on the
    floor (lateral, i.e. side slip). Call :meth:`sample` after each control tick.
    """

    def __init__(self, sim: object, wheels: Sequence[str], joints: Sequence[str], radius: float):
        self.sim = sim
        self.model = sim.model  # type: ignore[attr-defined]
        self.data = sim.data  # type: ignore[attr-defined]
        self.radius = radius
        obj = mujoco.mjtObj
        self.bodies = [int(mujoco.mj_name2id(self.model, obj.mjOBJ_BODY, w)) for w in wheels]
        self.joints = [int(mujoco.mj_name2id(self.model, obj.mjOBJ_JOINT, j)) for j in joints]
        if min(self.bodies + self.joints) < 0:
            raise ValueError(f"wheel bodies {list(wheels)} / joints {list(joints)} not all found")
        self.names = list(wheels)
        self.stats = {w: WheelSlipStats() for w in wheels}
        self._velocity = np.zeros(6)
        self._last_time: float | None = None

    def sample(self) -> None:
        """Account the current state (integrates over the time since the last sample)."""
        now = float(self.data.time)
        dt = 0.0 if self._last_time is None else now - self._last_time
        self._last_time = now
        touching = self._touching()
        for name, body, joint in zip(self.names, self.bodies, self.joints, strict=True):
            stats = self.stats[name]
            angle = float(self.data.qpos[self.model.jnt_qposadr[joint]])
            if stats._last_angle is not None:
                stats.spin += angle - stats._last_angle
            stats._last_angle = angle
            if dt <= 0 or body not in touching:
                continue
            axis = self.data.xaxis[joint]
            lateral = np.array([axis[0], axis[1], 0.0])
            lateral /= max(float(np.linalg.norm(lateral)), 1e-12)
            forward = np.array([lateral[1], -lateral[0], 0.0])  # lateral × z
            down = np.array([0.0, 0.0, -1.0]) + axis[2] * axis
            offset = self.radius * down / max(float(np.linalg.norm(down)), 1e-12)
            mujoco.mj_objectVelocity(
                self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, body, self._velocity, 0
            )
            omega, linear = self._velocity[:3], self._velocity[3:]
            point = linear + np.cross(omega, offset)
            side, along = float(point @ lateral), float(point @ forward)
            stats.samples += 1
            stats.lateral_max = max(stats.lateral_max, abs(side))
            stats.lateral_sum_sq += side * side
            stats.lateral_distance += abs(side) * dt
            stats.longitudinal_distance += abs(along) * dt
            stats.rolled += abs(float(linear @ forward)) * dt

    def _touching(self) -> set[int]:
        bodies: set[int] = set()
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            for geom in (contact.geom1, contact.geom2):
                bodies.add(int(self.model.geom_bodyid[geom]))
        return bodies

    def worst(self) -> WheelSlipStats:
        """The wheel with the largest lateral slip distance."""
        return max(self.stats.values(), key=lambda s: s.lateral_distance)

    def side_slip(self) -> float:
        """Largest distance a wheel slid sideways (m)."""
        return self.worst().lateral_distance

    def side_slip_speed(self) -> float:
        """Peak sideways slip speed of the wheel that slid furthest sideways (m/s)."""
        return self.worst().lateral_max

    def slip(self) -> float:
        """Largest distance a wheel slid, sideways plus along its rolling direction (m)."""
        return max(s.lateral_distance + s.longitudinal_distance for s in self.stats.values())

    def spins(self) -> list[float]:
        """How far each wheel turned (rad), in the order of the wheels."""
        return [s.spin for s in self.stats.values()]
