"""Cartesian admittance on the velocity IK (cartesio_cli/feedback/admittance.py): the law on
its own, its checks, and a Panda hand in MuJoCo pushed through its wrist F/T sensor."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest
from conftest import ROOT

from cartesio_cli.backends.base import RobotState
from cartesio_cli.errors import CartesioError
from cartesio_cli.feedback.admittance import Admittance
from cartesio_cli.session import Session
from cartesio_cli.stack import load_problem

PANDA = ROOT / "stacks" / "panda.yaml"
K, D = 200.0, 100.0  # N/m, N·s/m


def _module(**options: Any) -> tuple[Session, Admittance]:
    session = Session.build(PANDA)
    options = {"task": "EndEffector", "sensor": "panda_hand", **options}
    return session, Admittance(session.controller, **options)


def _reading(module: Admittance, session: Session, load: np.ndarray) -> RobotState:
    """The sensor's reading (its frame) when the arm carries the world wrench ``load``."""
    rotation = session.robot.data.oMf[module.frame].rotation
    sensors = {
        "panda_hand_force": rotation.T @ load[:3],
        "panda_hand_torque": rotation.T @ load[3:],
    }
    return RobotState(0.0, session.robot.q, session.robot.v, sensors)


def test_a_steady_push_shifts_the_reference_by_f_over_k_and_it_comes_back() -> None:
    """``D ẋ + K x = F``: the shift settles at ``(F − deadband) / K`` (time constant D/K),
    in the task's base axes; released, it decays; a large push stops at ``max_offset``."""
    session, module = _module(stiffness=[K, 20.0], damping=[D, 10.0], deadband=[0.5, 0.05])
    gravity = np.array([0.0, 0.0, 7.3, 0.0, 0.07, 0.0])  # what the arm carries at rest
    dt = 1e-3
    module.update(session.controller, _reading(module, session, gravity), dt)  # the tare
    push = np.array([10.0, 0.0, -6.0, 0.0, 0.0, 1.0])  # on the hand: the arm carries less
    for _ in range(int(10 * D / K / dt)):
        module.update(session.controller, _reading(module, session, gravity - push), dt)
    expected = np.array([9.5 / K, 0.0, -5.5 / K, 0.0, 0.0, 0.95 / 20.0])
    np.testing.assert_allclose(module.offset, expected, rtol=1e-3, atol=1e-9)
    shift = session.controller.get_task("EndEffector").task.reference_offset
    base = session.robot.frame_pose("panda_link0").rotation  # the task's base link
    np.testing.assert_allclose(shift[:3], base.T @ expected[:3], rtol=1e-3, atol=1e-9)
    for _ in range(int(D / K / dt)):  # one time constant after release: e⁻¹ of it is left
        module.update(session.controller, _reading(module, session, gravity), dt)
    assert module.offset[0] == pytest.approx(expected[0] / np.e, rel=0.02)
    huge = gravity - np.array([1e3, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(10_000):
        module.update(session.controller, _reading(module, session, huge), dt)
    assert module.offset[0] == pytest.approx(0.2)  # max_offset


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"task": "Postural"}, "'Postural' is a Postural task, not a pose one"),
        ({"sensor": "panda_hnd"}, "panda_hnd"),
        ({"stiffness": -1.0}, "admittance stiffness"),
        ({"damping": [1.0, 2.0, 3.0]}, "1, 2 or 6 numbers"),
    ],
)
def test_bad_options_are_refused_naming_them(options: dict[str, Any], match: str) -> None:
    with pytest.raises(CartesioError, match=match):
        _module(**options)


def test_without_its_sensor_the_backend_is_named() -> None:
    session, module = _module()
    state = RobotState(0.0, session.robot.q, session.robot.v, {"imu_gyro": np.zeros(3)})
    with pytest.raises(CartesioError, match="no sensor 'panda_hand_force'"):
        module.update(session.controller, state, 1e-3)


def test_the_panda_hand_yields_to_a_push_with_the_commanded_stiffness() -> None:
    """MuJoCo, position servos, closed loop: 10 N along x and 6 N down on the hand move it
    by ``(F − deadband) / K`` (force/displacement within 10 % of K), and it returns to its
    reference once released."""
    problem = load_problem(PANDA)
    problem.targets = {}
    problem.feedback = [
        {"type": "Admittance", "task": "EndEffector", "sensor": "panda_hand",
         "stiffness": [K, 20.0], "damping": [D, 10.0]},
    ]  # fmt: skip
    session = Session.build(problem, backend="mujoco", feedback=True)
    loop, sim = session.loop, session.backend
    hand = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "panda_hand")
    tool = loop.controller.get_task("EndEffector")
    for _ in range(500):
        loop.tick()
    start = tool.get_current_pose().translation.copy()
    push = np.array([10.0, 0.0, -6.0])
    sim.data.xfrc_applied[hand, :3] = push
    for _ in range(3000):
        loop.tick()
    moved = tool.get_current_pose().translation - start
    np.testing.assert_allclose(moved, [9.5 / K, 0.0, -5.5 / K], atol=1e-3)
    assert push[0] / moved[0] == pytest.approx(K, rel=0.1)
    assert push[2] / moved[2] == pytest.approx(K, rel=0.1)
    sim.data.xfrc_applied[hand, :3] = 0.0
    for _ in range(3000):
        loop.tick()
    assert np.linalg.norm(tool.get_current_pose().translation - start) < 1e-3
    assert loop.stats.statuses == {"ok": 6500}
