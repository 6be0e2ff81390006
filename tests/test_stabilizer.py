"""The CoP computation, the admittance law, and the stabilizer under a push in MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import G1_FEET as FEET
from conftest import ROOT

from cartesio_cli.backends.base import RobotState
from cartesio_cli.errors import CartesioError
from cartesio_cli.feedback.stabilizer import center_of_pressure
from cartesio_cli.runtime.commands import Command
from cartesio_cli.session import Session
from cartesio_cli.stack import load_problem


def _sensor_reading(point_in_sensor: np.ndarray, ground_force: np.ndarray) -> tuple:  # type: ignore[type-arg]
    """What a sensor reads when the ground pushes ``ground_force`` at ``point`` (sensor frame)."""
    torque = np.cross(point_in_sensor, ground_force)
    return -ground_force, -torque  # the sensor measures the leg's wrench on the foot


def test_center_of_pressure_recovers_the_contact_points() -> None:
    left = pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.035]))
    right = pin.SE3(pin.rpy.rpyToMatrix(np.array([0, 0, 0.3])), np.array([0.0, -0.1, 0.035]))
    f_left, t_left = _sensor_reading(np.array([0.02, 0.01, -0.035]), np.array([1.0, -2.0, 300.0]))
    f_right, t_right = _sensor_reading(np.array([-0.01, 0.0, -0.035]), np.array([0.0, 0.0, 100.0]))
    cop, total = center_of_pressure(
        [(left, f_left, t_left, 0.035), (right, f_right, t_right, 0.035)]
    )  # type: ignore[misc]
    p_left = left.act(np.array([0.02, 0.01, -0.035]))[:2]
    p_right = right.act(np.array([-0.01, 0.0, -0.035]))[:2]
    np.testing.assert_allclose(cop, (300 * p_left + 100 * p_right) / 400, atol=1e-12)
    assert total == pytest.approx(400.0)
    # An unloaded foot does not count; no loaded foot at all gives None.
    assert center_of_pressure([(left, -np.array([0, 0, 1.0]), np.zeros(3), 0.035)]) is None


def _kinematic_stabilizer():  # type: ignore[no-untyped-def]
    problem = load_problem(ROOT / "stacks" / "g1.yaml")
    problem.targets = {}
    problem.feedback = [{"type": "Stabilizer", "feet": FEET}]
    session = Session.build(problem)
    return session, session.loop.modules[0]


def _hold_cop(stabilizer, cop: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    stabilizer.measure = lambda state, model: (cop.copy(), 300.0)


def test_admittance_law_moves_the_com_with_the_cop_error_and_leaks_back() -> None:
    session, stabilizer = _kinematic_stabilizer()
    ci, dt = session.controller, session.loop.dt
    robot = session.robot
    ref = robot.com()[:2]
    K, tau, T = stabilizer.gain, stabilizer.leak, stabilizer.washout
    state = RobotState(0.0, robot.q, robot.v, {"x": np.zeros(3)})
    _hold_cop(stabilizer, ref)  # switched on at rest
    for _ in range(10):
        stabilizer.update(ci, state, dt)
    # Then a measured CoP 2 cm to the left of the reference, held for 0.1 s.
    _hold_cop(stabilizer, ref + [0.0, 0.02])
    for _ in range(100):
        stabilizer.update(ci, state, dt)
    # dδ/dt = K e exp(−t/T) − δ/τ  (a step e through the washout), from δ(0) = 0
    t = 0.1
    expected = K * 0.02 * (np.exp(-t / T) - np.exp(-t / tau)) / (1 / tau - 1 / T)
    assert stabilizer.offset[1] == pytest.approx(expected, rel=0.05)  # the 5 ms CoP filter lags
    assert abs(stabilizer.offset[0]) < 1e-12
    np.testing.assert_allclose(ci.get_task("Com").task.reference_offset[:2], stabilizer.offset)
    # Error gone: the offset returns to zero (leak τ, washout T).
    _hold_cop(stabilizer, ref)
    for _ in range(8000):
        stabilizer.update(ci, state, dt)
    assert np.linalg.norm(stabilizer.offset) < 0.01 * expected
    # Saturation at max_offset.
    _hold_cop(stabilizer, ref + [0.0, 1.0])
    for _ in range(200):
        stabilizer.update(ci, state, dt)
    assert np.linalg.norm(stabilizer.offset) == pytest.approx(stabilizer.max_offset)


def test_a_steady_cop_error_leaves_no_steady_com_shift() -> None:
    """Servo sag or a carried load shift the CoP for good: the washout must not chase it
    (a CoM moved towards a steady error moves the CoP further: positive feedback)."""
    session, stabilizer = _kinematic_stabilizer()
    ci, dt, robot = session.controller, session.loop.dt, session.robot
    state = RobotState(0.0, robot.q, robot.v, {"x": np.zeros(3)})
    _hold_cop(stabilizer, robot.com()[:2])
    for _ in range(100):
        stabilizer.update(ci, state, dt)
    _hold_cop(stabilizer, robot.com()[:2] + [0.02, -0.01])  # a load taken: the CoP moves
    peak = 0.0
    for _ in range(10000):
        stabilizer.update(ci, state, dt)
        peak = max(peak, float(np.linalg.norm(stabilizer.offset)))
    assert peak > 0.005  # it did respond to the onset
    assert np.linalg.norm(stabilizer.offset) < 0.01 * peak


def test_an_error_present_at_switch_on_gives_no_kick() -> None:
    session, stabilizer = _kinematic_stabilizer()
    ci, dt, robot = session.controller, session.loop.dt, session.robot
    state = RobotState(0.0, robot.q, robot.v, {"x": np.zeros(3)})
    _hold_cop(stabilizer, robot.com()[:2] + [0.02, 0.0])  # servo sag, say, before switch-on
    for _ in range(2000):
        stabilizer.update(ci, state, dt)
        assert np.linalg.norm(stabilizer.offset) < 2e-4  # only the CoP filter's first ticks


def test_it_is_switched_at_run_time_by_command_and_checks_its_options() -> None:
    session, stabilizer = _kinematic_stabilizer()
    session.loop.commands.submit(
        Command("set_module", None, {"name": "stabilizer", "enabled": False})
    )
    session.loop.tick()
    assert not stabilizer.enabled
    with pytest.raises(CartesioError, match="unknown feedback module 'stabiliser'"):
        session.loop.module("stabiliser")
    problem = load_problem(ROOT / "stacks" / "g1.yaml")
    problem.feedback = [{"type": "Stabilizer", "feet": [{"link": "left_foot"}]}]
    with pytest.raises(CartesioError, match="left_foot"):
        Session.build(problem)
    problem.feedback = [{"type": "Stabilizer", "feet": FEET, "washout": 0.0}]
    with pytest.raises(CartesioError, match="washout must be a positive number"):
        Session.build(problem)
    problem.feedback = [{"type": "Stabiliser"}]
    with pytest.raises(CartesioError, match="did you mean 'Stabilizer'"):
        Session.build(problem)


def _push(force: float, stabilized: bool, duration: float = 2.5) -> tuple[float, float, float]:
    """Peak CoP excursion (m) after a 0.1 s lateral push, worst tilt (deg), final height."""
    problem = load_problem(ROOT / "stacks" / "g1.yaml")
    problem.targets = {}
    problem.feedback = [{"type": "Stabilizer", "feet": FEET, "enabled": stabilized}]
    session = Session.build(problem, backend="mujoco")
    backend, loop = session.backend, session.loop
    stabilizer = loop.modules[0]
    pelvis = mujoco.mj_name2id(backend.model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")  # type: ignore[attr-defined]
    cops, tilt = [], 0.0
    for k in range(round(duration / loop.dt)):
        t = k * loop.dt
        backend.data.xfrc_applied[pelvis, :3] = [0.0, force, 0.0] if 1.0 <= t < 1.1 else 0.0  # type: ignore[attr-defined]
        loop.tick()
        cops.append(stabilizer.measure(backend.read(), session.robot)[0])
        if t >= 1.0:
            z = backend.base_pose().rotation[:, 2]  # type: ignore[attr-defined]
            tilt = max(tilt, float(np.degrees(np.arccos(z[2]))))
    y = np.array(cops)[:, 1]
    rest = y[900:1000].mean()
    return float(np.max(y[1000:3000] - rest)), tilt, float(backend.base_pose().translation[2])  # type: ignore[attr-defined]


@pytest.mark.slow
def test_the_stabilizer_reduces_the_cop_excursion_of_a_push() -> None:
    off, tilt_off, _ = _push(80.0, stabilized=False)
    # 8 s: the stabilized robot must also stay standing long after the push
    on, tilt_on, height_on = _push(80.0, stabilized=True, duration=8.0)
    print(f"peak CoP excursion: {off * 1e3:.1f} mm without, {on * 1e3:.1f} mm with the stabilizer")
    assert on < 0.8 * off
    assert tilt_on < 10.0 and height_on > 0.7  # upright
