"""The backend protocol: where joint commands go and where the measured state comes from.

A backend that *simulates* the robot also offers the simulator's ground truth (body poses,
contacts, the scene's objects) and its model for rendering: :class:`SimulatedBackend`. It
says so with ``simulated = True``; callers ask :func:`simulation_of`, never a backend's name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

if TYPE_CHECKING:
    import pinocchio as pin

    from cartesio_cli.robot.collision import Obstacle
    from cartesio_cli.stack.scene import SceneObject


@dataclass
class RobotState:
    """Measured (or, on the kinematic backend, commanded) robot state."""

    time: float
    q: np.ndarray
    v: np.ndarray
    sensors: dict[str, np.ndarray] = field(default_factory=dict)


class Backend(Protocol):
    """A robot: kinematic integration, a simulator or hardware."""

    name: str

    def read(self) -> RobotState:
        """The latest state."""
        ...

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray, torque: np.ndarray | None = None) -> None:
        """Joint position and velocity references (Pinocchio's q and v layout), and the
        joint torques of a controller that computes them (size nv; ``None`` from a
        velocity-level controller). A backend with torque control applies the torque; one
        without follows the references."""
        ...

    def step(self, dt: float) -> None:
        """Advance the robot by one control period."""
        ...


class SimulatedBackend(Backend, Protocol):
    """A backend that simulates the robot: ground truth beyond the joint state.

    The recorder logs it, behaviours' checks measure it, the CLI summarises it and the
    renderer draws ``model``/``data`` (MuJoCo's ``MjModel``/``MjData``). Such a backend
    declares the capability with the class attribute ``simulated = True``.
    """

    simulated: bool
    model: Any
    data: Any

    @property
    def objects(self) -> Sequence[SceneObject]:
        """The scene objects being simulated."""
        ...

    def measured_q(self) -> np.ndarray:
        """The simulated joint positions (Pinocchio's q layout)."""
        ...

    def measured_v(self) -> np.ndarray:
        """The simulated joint velocities (Pinocchio's v layout)."""
        ...

    def body_pose(self, name: str) -> pin.SE3:
        """World pose of a simulated body (a robot link or a scene object)."""
        ...

    def base_pose(self) -> pin.SE3:
        """World pose of the robot's base."""
        ...

    def object_poses(self) -> dict[str, pin.SE3]:
        """World pose of every scene object."""
        ...

    def contact_forces(self) -> dict[tuple[str, str], np.ndarray]:
        """Contact forces between pairs of bodies."""
        ...

    def contact_bodies(self, other: str = "world") -> set[str]:
        """The bodies touching ``other``."""
        ...

    def show_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Simulate exactly these run-time obstacles (solid, fixed in the world) from now on."""
        ...


def simulation_of(backend: object) -> SimulatedBackend | None:
    """``backend`` if it simulates the robot (it has ground truth to offer), else ``None``.

    Reads the declared capability (``simulated = True``): cheap enough to ask every tick.
    """
    if getattr(backend, "simulated", False) is True:
        return cast(SimulatedBackend, backend)
    return None
