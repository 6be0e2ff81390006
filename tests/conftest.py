"""Shared helpers: robots and controllers built from the shipped robot files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.robot import RobotConfig, RobotModel
from cartesio_cli.stack import problem_from_dict

ROOT = Path(__file__).resolve().parents[1]


def panda_impedance_stack(stiffness: float) -> dict[str, Any]:
    """A Panda hand held by a spring (``Interaction``, ``stiffness`` N/m) on the acceleration
    controller, a soft posture below, in free space."""
    return {
        "robot": str(ROOT / "robots" / "panda.yaml"),
        "controller": "acceleration",
        "stack": [["Hand"], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits"],
        "Hand": {
            "type": "Interaction",
            "distal_link": "panda_hand_tcp",
            "stiffness": [stiffness] * 3 + [40.0] * 3,
            "damping": [60.0] * 3 + [4.0] * 3,
        },
        "Postural": {"type": "Postural", "lambda": 0.001},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
    }


# G1's feet for the stabilizer: the ankle links with their F/T sensors, the sole below them
G1_FEET = [
    {"link": "left_ankle_roll_link", "sole_depth": 0.035},
    {"link": "right_ankle_roll_link", "sole_depth": 0.035},
]

# Panda: the hand at top priority, a posture below, joint and velocity limits.
PANDA_HAND_STACK: dict[str, Any] = {
    "robot": str(ROOT / "robots" / "panda.yaml"),
    "stack": [["Hand"], ["Postural"]],
    "constraints": ["JointLimits", "VelocityLimits"],
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.2},
    "Postural": {"type": "Postural", "lambda": 0.01},
    "JointLimits": {"type": "JointLimits"},
    "VelocityLimits": {"type": "VelocityLimits"},
}


def robot(name: str) -> RobotModel:
    """A fresh model of a shipped robot (robots/<name>.yaml)."""
    return RobotModel(RobotConfig.load(ROOT / "robots" / f"{name}.yaml"))


def controller(name: str, stack: dict[str, Any], dt: float = 1e-3) -> IkController:
    """An IK controller for a stack given as a mapping (the YAML structure)."""
    return IkController(robot(name), problem_from_dict(stack), dt)


def run(ctl: IkController, ticks: int, check: Any = None) -> np.ndarray:
    """Run ``ticks`` control periods on the kinematic model; ``check(ctl, x)`` after each."""
    r = ctl.robot
    q = r.q.copy()
    for _ in range(ticks):
        r.update(q)
        result = ctl.solve()
        assert result.ok, result.message
        if check is not None:
            check(ctl, result.x)
        q = r.integrate(q, result.x, ctl.dt)
    r.update(q)
    return q


@pytest.fixture
def panda() -> RobotModel:
    return robot("panda")


@pytest.fixture
def centauro() -> RobotModel:
    return robot("centauro")
