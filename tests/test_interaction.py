"""Cartesian impedance (``Interaction``, issue #18): a spring and a damper on a link, measured
in MuJoCo on the torque controller — and a Cartesian task on the velocity IK."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, controller, robot, run

from cartesio_cli.errors import CartesioError
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

PULL = 0.05  # m: how far the external force pulls the hand off its reference


def _stack(stiffness: float) -> dict[str, Any]:
    damping = 2.0 * np.sqrt(stiffness * 3.0)  # about critical for the hand's ~3 kg
    return {
        "robot": str(ROOT / "robots" / "panda.yaml"),
        "stack": [["Hand"], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits", "TorqueLimits"],
        "Hand": {
            "type": "Interaction",
            "distal_link": "panda_hand_tcp",
            "stiffness": [stiffness] * 3 + [30.0] * 3,
            "damping": [damping] * 3 + [3.0] * 3,
        },
        "Postural": {"type": "Postural", "lambda": 1e-5},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
        "TorqueLimits": {"type": "TorqueLimits"},
    }


@pytest.mark.parametrize("stiffness", [300.0, 800.0])
def test_the_hand_yields_to_a_force_with_the_commanded_stiffness_and_comes_back(
    stiffness: float,
) -> None:
    """MuJoCo, torque motors, closed loop: a force of ``K · 5 cm`` pushes the tool frame down;
    at rest it has moved by ``F / K`` (force over displacement within 10 % of ``K``), and
    back on its reference when the force is gone."""
    problem = problem_from_dict(_stack(stiffness), ROOT / "stacks" / "test.yaml")
    session = Session.build(problem, backend="mujoco", feedback=True, controller="acceleration")
    loop, sim = session.loop, session.backend
    model, data = sim.model, sim.data
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "panda_hand")
    robot = loop.robot

    def tool() -> np.ndarray:
        robot.update(sim.measured_q())
        return robot.frame_pose("panda_hand_tcp").translation.copy()

    for _ in range(500):
        loop.tick()
    rest = tool()
    force = np.array([0.0, 0.0, -stiffness * PULL])
    for _ in range(3000):
        data.qfrc_applied[:] = 0.0
        mujoco.mj_applyFT(model, data, force, np.zeros(3), tool(), hand, data.qfrc_applied)
        loop.tick()
    moved = tool() - rest
    assert abs(moved[2] + PULL) < 0.1 * PULL, moved
    assert force[2] / moved[2] == pytest.approx(stiffness, rel=0.1)
    assert np.linalg.norm(moved[:2]) < 0.1 * PULL  # it yields along the force only
    data.qfrc_applied[:] = 0.0
    for _ in range(3000):
        loop.tick()
    assert np.linalg.norm(tool() - rest) < 2e-3
    assert loop.stats.statuses == {"ok": 6500}
    assert loop.stats.position_violations == loop.stats.velocity_violations == 0


def test_on_the_velocity_ik_it_is_a_cartesian_task() -> None:
    stack = _stack(300.0)
    stack["constraints"] = ["JointLimits", "VelocityLimits"]
    stack["Hand"]["lambda"] = 0.1
    ctl = controller("panda", stack)
    task: Any = ctl.task("Hand")
    goal = pin.SE3(task.reference.rotation, task.reference.translation + [0.05, 0.0, -0.05])
    task.reference = goal
    run(ctl, 300)
    assert np.linalg.norm(task.e) < 1e-6


def test_stiffness_and_damping_are_checked_per_axis() -> None:
    stack = _stack(300.0)
    stack["Hand"]["stiffness"] = 200.0  # one number: every axis
    problem = problem_from_dict(stack)
    assert problem.levels[0].tasks[0].params["stiffness"] == [200.0] * 6
    for bad in ([1.0, 2.0], [-1.0] * 6, [float("nan")] * 6, 1e9):
        stack["Hand"]["stiffness"] = bad
        with pytest.raises(CartesioError) as caught:
            problem_from_dict(stack)
        assert caught.value.key == "stiffness" and caught.value.task == "Hand"


def test_pressing_a_table_with_the_springs_force_and_with_a_commanded_force() -> None:
    """The hand on a fixed table (MuJoCo, torque motors): at rest the table pushes back with
    exactly the spring's force ``K (x − x_ref)``, so a reference ``10 N / K`` into the
    surface presses with 10 N; and with the reference on the surface, a commanded force
    reference of 10 N down presses with 10 N (10 ± 1 N measured from MuJoCo's contacts)."""
    stiffness = 500.0
    stack = _stack(stiffness)
    stack["Hand"]["damping"] = [80.0] * 3 + [3.0] * 3
    model = robot("panda")
    model.update(model.q_home)
    x, y, z = model.frame_pose("panda_hand_tcp").translation
    top = z - 0.03  # the table's surface, 3 cm under the tool frame
    stack["scene"] = [
        {"name": "table", "type": "box", "size": [0.3, 0.3, 0.1], "fixed": True,
         "pose": [float(x), float(y), float(top - 0.05)]},
    ]  # fmt: skip
    problem = problem_from_dict(stack, ROOT / "stacks" / "test.yaml")
    session = Session.build(problem, backend="mujoco", feedback=True, controller="acceleration")
    loop, sim = session.loop, session.backend
    hand = loop.controller.get_task("Hand")
    reference, _ = hand.get_pose_reference()

    def press(height: float) -> tuple[float, float]:
        """Reference at ``height``; after 3 s: the table's push up, the tool frame's z."""
        goal = pin.SE3(reference.rotation, np.array([x, y, height]))
        hand.set_pose_reference(goal)
        for _ in range(3000):
            loop.tick()
        up = sum(-f[2] for (a, b), f in sim.contact_forces().items() if b == "table")
        loop.robot.update(sim.measured_q())
        return float(up), float(loop.robot.frame_pose("panda_hand_tcp").translation[2])

    touch_force, touching = press(top - 0.005)  # the fingers on the table: where is the tool?
    assert touch_force == pytest.approx(stiffness * (touching - (top - 0.005)), rel=0.02)
    target = touching - 10.0 / stiffness
    force, height = press(target)
    assert force == pytest.approx(10.0, abs=1.0)
    assert force == pytest.approx(stiffness * (height - target), rel=0.01)
    hand.set_force_reference([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])  # the hand pushes down 10 N
    force, height = press(touching)
    print(f"commanded 10 N: measured {force:.2f} N (spring {stiffness * (height - touching):.2f})")
    assert force == pytest.approx(10.0, abs=1.0)
    assert force == pytest.approx(10.0 + stiffness * (height - touching), rel=0.01)
    assert loop.stats.statuses == {"ok": 9000}
