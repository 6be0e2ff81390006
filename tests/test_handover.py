"""G1 box pick and hand-over (behaviors/handover.py): kinematic flow, failures, MuJoCo physics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from behaviour_outcomes import HANDOVER_STATES as STATES
from behaviour_outcomes import check_handover
from conftest import ROOT

from cartesio_cli.behave import load_behaviour, run_behaviour
from cartesio_cli.behave.launch import open_session
from cartesio_cli.behave.measure import yaw

BEHAVIOUR = ROOT / "behaviors" / "handover.py"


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
    hands = ("left_rubber_hand", "right_rubber_hand")
    torso_yaw_before = yaw(robot.frame_pose("torso_link"))
    samples: list[tuple[float, np.ndarray]] = []  # (time, both hands' world positions)
    robot.every_tick(
        lambda: samples.append(
            (robot.time, np.concatenate([robot.frame_pose(h).translation for h in hands]))
        )
    )
    result = run_behaviour(cls(), robot)
    assert result.success, result.message
    assert [t.source for t in result.transitions] == STATES
    for task in ("LeftHand", "RightHand"):
        assert robot.task(task).get_base_link() == "torso_link"
    # No simulation, so no measured checks: the IK's own hands must hold still (world) through
    # the switch, at most 1 mm/s (a jump of 1 mm in one 2 ms tick would be 500 mm/s).
    ends = {t.source: t.time for t in result.transitions}
    start, end = ends["lift_box"], ends["switch_base"]
    times = np.array([t for t, _ in samples])
    positions = np.array([p for _, p in samples])
    inside = np.flatnonzero((times > start) & (times <= end))
    assert len(inside) > 100  # 0.4 s at 500 Hz
    steps = np.diff(positions[inside[0] - 1 : inside[-1] + 1], axis=0).reshape(-1, 2, 3)
    speeds = np.linalg.norm(steps, axis=2) / np.diff(times[inside[0] - 1 : inside[-1] + 1])[:, None]
    assert speeds.max() < 1e-3, f"{speeds.max() * 1e3:.2f} mm/s across the base-link switch"
    turned = math.degrees(yaw(robot.frame_pose("torso_link")) - torso_yaw_before)
    assert abs(turned - 45.0) <= 3.0, f"the torso turned {turned:.1f}°"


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
    check_handover(result)
    assert result.wall < 60.0
