"""The outcomes the MuJoCo behaviour tests judge, written once: the shipped behaviours'
tests and the same behaviours run with the collision constraint on check the same things."""

from __future__ import annotations

from typing import Any

import numpy as np

PICK_BOX_STATES = [
    "clear_knees",
    "reach_box",
    "squeeze_box",
    "lift_box",
    "load_wheeled",
    "turn_waist",
    "release",
]
HANDOVER_STATES = ["reach_box", "squeeze_box", "lift_box", "switch_base", "turn_torso"]


def check_pick_box(result: Any, robot: Any, base0: Any) -> None:
    """behaviors/pick_box.py did the paper's steps (``base0``: the base pose at the start)."""
    metrics = result.metrics
    assert result.success, result.message
    assert [t.source for t in result.transitions] == PICK_BOX_STATES
    assert robot.controller_name == "wheeled"
    # the paper's first step, measured on the simulated joints: each front knee moves, the
    # front wheels roll to let it, no wheel slips on the floor or leaves it
    assert metrics["front knee change (rad)"] >= 0.2
    assert metrics["wheel slip in knee change (m)"] < 0.01
    # held by friction only (the box is a free body; nothing welds it), high enough
    assert metrics["squeeze force (N)"] > 20.0
    assert metrics["lift (m)"] >= 0.15
    assert metrics["lowest box height in turn (m)"] >= 0.15
    # 90° ± 5° through the wheels: every wheel turned, on the spot, no side slip
    assert abs(metrics["pelvis yaw change (deg)"] - 90.0) <= 5.0
    assert all(abs(spin) > 5.0 for spin in metrics["wheel turns (rad)"])
    assert metrics["max side slip distance (m)"] <= 0.01
    moved = robot.simulation.base_pose().translation - base0.translation
    assert np.linalg.norm(moved[:2]) < 0.05
    # the box rests on the ground again, the robot stands upright on its wheels
    assert metrics["box height after release (m)"] <= 0.02
    assert metrics["pelvis tilt after release (deg)"] < 5.0


def check_handover(result: Any) -> None:
    """behaviors/handover.py lifted the box by friction, turned and held it."""
    metrics = result.metrics
    assert result.success, result.message
    assert [t.source for t in result.transitions] == HANDOVER_STATES
    assert metrics["squeeze force (N)"] > 15.0
    assert metrics["lift (m)"] >= 0.15
    assert metrics["worst box slip in turn (m)"] <= 0.04
    assert metrics["hand speed after switch (mm/s)"] <= (
        2.0 * metrics["hand speed before switch (mm/s)"] + 5.0
    )
    assert abs(metrics["torso yaw change, measured (deg)"] - 45.0) <= 5.0
    assert metrics["pelvis tilt (deg)"] < 10.0
