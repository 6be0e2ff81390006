"""Subtask: rows of a parent task at their own priority (the parent need only be defined)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml
from conftest import ROOT, controller, run

# CartesI/O's own pattern: the parent ("Hand") is defined but only its subtask is stacked.
SUBTASK_STACK = {
    "robot": str(ROOT / "robots" / "panda.yaml"),
    "stack": [["HandPosition"], ["Postural"]],
    "constraints": ["JointLimits"],
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.1},
    "HandPosition": {"type": "Subtask", "task": "Hand", "indices": [0, 1, 2], "lambda": 0.1},
    "Postural": {"type": "Postural", "lambda": 0.01},
    "JointLimits": {"type": "JointLimits"},
}


def test_a_subtask_of_an_unstacked_parent_tracks_the_parents_reference() -> None:
    ctl = controller("panda", SUBTASK_STACK)
    assert [t.label for t in ctl.levels[0]] == ["HandPosition"]
    hand = ctl.get_task("Hand")  # the parent has a handle: references go through it
    start = ctl.robot.frame_pose("panda_hand_tcp")
    target = pin.SE3(
        pin.rpy.rpyToMatrix(np.array([0.0, 0.0, 1.0])) @ start.rotation,
        start.translation + [0.05, -0.05, -0.1],
    )
    ctl.task("Hand").reference = target
    assert hand.name == "Hand"
    run(ctl, 1500)
    reached = ctl.robot.frame_pose("panda_hand_tcp")
    assert np.linalg.norm(reached.translation - target.translation) < 1e-6
    # Only the position rows are controlled: the 1 rad turn asked of the parent is not done.
    turned = np.linalg.norm(pin.log3(start.rotation.T @ reached.rotation))
    assert turned < 0.5


def test_cartesio_check_accepts_the_subtask_stack(tmp_path: Path) -> None:
    path = tmp_path / "subtask.yaml"
    path.write_text(yaml.safe_dump(SUBTASK_STACK))
    done = subprocess.run(
        [sys.executable, "-m", "cartesio_cli.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "HandPosition" in done.stdout and "of Hand" in done.stdout
