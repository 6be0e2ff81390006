"""The backend protocol: where joint commands go and where the measured state comes from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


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

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Joint position and velocity references (Pinocchio's q and v layout)."""
        ...

    def step(self, dt: float) -> None:
        """Advance the robot by one control period."""
        ...
