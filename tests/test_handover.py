"""G1 box pick and hand-over (behaviors/handover.py): kinematic flow, failures, MuJoCo physics."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import ROOT

from cartesio_cli.behave import load_behaviour, run_behaviour
from cartesio_cli.behave.launch import open_session

BEHAVIOUR = ROOT / "behaviors" / "handover.py"
STATES = ["reach_box", "squeeze_box", "lift_box", "switch_base", "turn_torso"]


def stack_with_box(tmp_path: Path, position: list[float]) -> Path:
    """stacks/g1_handover.yaml with the box moved (robot path made absolute)."""
    data = yaml.safe_load((ROOT / "stacks" / "g1_handover.yaml").read_text())
    data["robot"] = str(ROOT / "robots" / "g1.yaml")
    data["scene"][1]["pose"] = position
    path = tmp_path / "handover_stack.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_stack_has_the_stabilizer_and_world_hands() -> None:
    cls = load_behaviour(BEHAVIOUR)
    session, robot = open_session(cls, BEHAVIOUR, "kinematic")
    assert [m.name for m in session.loop.modules] == ["stabilizer"]
    for task in ("LeftHand", "RightHand"):
        assert robot.task(task).get_base_link() == "world"


def test_kinematic_run_switches_base_link_without_a_jump_and_turns_the_torso() -> None:
    cls = load_behaviour(BEHAVIOUR)
    session, robot = open_session(cls, BEHAVIOUR, "kinematic")
    result = run_behaviour(cls(), robot)
    assert result.success, result.message
    assert [t.source for t in result.transitions] == STATES
    for task in ("LeftHand", "RightHand"):
        assert robot.task(task).get_base_link() == "torso_link"
    metrics = result.metrics
    assert (
        metrics["hand speed after switch (mm/s)"]
        <= metrics["hand speed before switch (mm/s)"] + 1.0
    )
    assert abs(metrics["torso yaw change (deg)"] - 45.0) <= 3.0


def test_a_box_out_of_reach_fails_at_once_with_a_clear_message(tmp_path: Path) -> None:
    cls = load_behaviour(BEHAVIOUR)
    far = type("FarBox", (cls,), {"stack": str(stack_with_box(tmp_path, [1.2, 0.0, 0.66]))})
    session, robot = open_session(far, BEHAVIOUR, "kinematic")
    result = run_behaviour(far(), robot)
    assert not result.success and result.final_state == "failed"
    assert result.message == (
        "reach_box: box 'box' is 1.20 m from the torso: out of the arms' reach (at most 0.45 m)"
    )


@pytest.mark.slow
def test_handover_in_mujoco_holds_the_box_by_friction() -> None:
    pytest.importorskip("mujoco")
    cls = load_behaviour(BEHAVIOUR)
    session, robot = open_session(cls, BEHAVIOUR, "mujoco")
    result = run_behaviour(cls(), robot)
    session.close()
    metrics = result.metrics
    print(metrics, f"{result.duration:.1f} s simulated in {result.wall:.1f} s")
    assert result.success, result.message
    assert [t.source for t in result.transitions] == STATES
    assert metrics["squeeze force (N)"] > 15.0
    assert metrics["lift (m)"] >= 0.15
    assert metrics["worst box slip in turn (m)"] <= 0.04
    assert metrics["hand speed after switch (mm/s)"] <= (
        2.0 * metrics["hand speed before switch (mm/s)"] + 5.0
    )
    assert abs(metrics["torso yaw change, measured (deg)"] - 45.0) <= 5.0
    assert metrics["pelvis tilt (deg)"] < 10.0
    assert result.wall < 60.0
