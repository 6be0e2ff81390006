"""The paper's CENTAURO box pick (behaviors/pick_box.py), judged by physics in MuJoCo."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from behaviour_outcomes import check_pick_box
from conftest import ROOT

from cartesio_cli.behave import load_behaviour, run_behaviour
from cartesio_cli.behave.launch import open_session

BEHAVIOUR = ROOT / "behaviors" / "pick_box.py"


def stack_with_box(tmp_path: Path, position: list[float]) -> Path:
    """stacks/centauro_box.yaml with the box moved (robot path made absolute)."""
    data = yaml.safe_load((ROOT / "stacks" / "centauro_box.yaml").read_text())
    data["robot"] = str(ROOT / "robots" / "centauro.yaml")
    data["scene"][0]["pose"] = position
    path = tmp_path / "box_stack.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_pick_box_turn_and_put_down_in_mujoco() -> None:
    pytest.importorskip("mujoco")
    cls = load_behaviour(BEHAVIOUR)
    session, robot = open_session(cls, BEHAVIOUR, "mujoco")
    sim = robot.simulation
    base0 = sim.base_pose()
    result = run_behaviour(cls(), robot)
    session.close()
    metrics = result.metrics
    print(metrics, f"{result.duration:.1f} s simulated in {result.wall:.1f} s")
    check_pick_box(result, robot, base0)


def test_a_box_out_of_reach_fails_at_once_with_a_clear_message(tmp_path: Path) -> None:
    cls = load_behaviour(BEHAVIOUR)
    cls_far = type("FarBox", (cls,), {"stack": str(stack_with_box(tmp_path, [2.0, 0.0, 0.25]))})
    session, robot = open_session(cls_far, BEHAVIOUR, "kinematic")
    result = run_behaviour(cls_far(), robot)
    assert not result.success and result.final_state == "failed"
    assert result.message == (
        "reach_box: box 'box' is 2.00 m from the pelvis: out of the arms' reach (at most 0.95 m)"
    )
    assert [t.target for t in result.transitions] == ["reach_box", "failed"]


def test_a_box_too_low_to_grasp_fails_after_trying(tmp_path: Path) -> None:
    cls = load_behaviour(BEHAVIOUR)
    stack = stack_with_box(tmp_path, [0.85, 0.0, 0.25])  # within the radius, beyond the arms
    cls_low = type("LowBox", (cls,), {"stack": str(stack)})
    session, robot = open_session(cls_low, BEHAVIOUR, "kinematic")
    result = run_behaviour(cls_low(), robot)
    assert result.final_state == "failed" and result.message is not None
    assert result.message.startswith("reach_box: task '")
    assert "from the target" in result.message and "out of reach?" in result.message
    assert robot.time < 20.0  # bounded: the approach, its settle time, then give up
