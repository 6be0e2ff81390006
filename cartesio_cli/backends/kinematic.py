"""Kinematic backend: the robot is exactly where the controller commands it."""

from __future__ import annotations

import numpy as np

from cartesio_cli.backends.base import RobotState


class KinematicBackend:
    """Takes the commanded configuration as the new state (no dynamics)."""

    name = "kinematic"
    simulated = False  # no ground truth beyond the commanded state

    def __init__(self, q0: np.ndarray, nv: int) -> None:
        self.time = 0.0
        self.q = q0.copy()
        self.v = np.zeros(nv)
        self._q_ref = self.q.copy()
        self._v_ref = self.v.copy()

    def read(self) -> RobotState:
        """The last commanded state."""
        return RobotState(self.time, self.q, self.v)

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray, torque: np.ndarray | None = None) -> None:
        """Store the references; they become the state at the next :meth:`step` (a torque is
        not used: the controller's next velocity is already integrated into ``q_ref``)."""
        self._q_ref = q_ref
        self._v_ref = v_ref

    def step(self, dt: float) -> None:
        """Move to the commanded configuration."""
        self.q = self._q_ref.copy()
        self.v = self._v_ref.copy()
        self.time += dt
