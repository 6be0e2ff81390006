"""The ``acceleration`` controller (issue #18, fixed-base part): the velocity IK's stack solved
for joint accelerations, with torques out — on the kinematic backend and on MuJoCo motors."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, robot

from cartesio_cli.controllers.acceleration import AccelerationController
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

DT = 1e-3
PANDA = str(ROOT / "robots" / "panda.yaml")


def _stack(**extra: Any) -> dict[str, Any]:
    stack: dict[str, Any] = {
        "robot": PANDA,
        "stack": [["Hand"], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits"],
        "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.05},
        "Postural": {"type": "Postural", "lambda": 0.01},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
    }
    stack.update(extra)
    return stack


def _session(stack: dict[str, Any], **options: Any) -> Session:
    problem = problem_from_dict(stack, ROOT / "stacks" / "test.yaml")
    return Session.build(problem, controller="acceleration", **options)


def _moved(pose: pin.SE3, dp: list[float]) -> pin.SE3:
    return pin.SE3(pose.rotation, pose.translation + np.array(dp))


def test_the_drifts_are_the_time_derivative_of_the_jacobians_times_v() -> None:
    """``J̇ v`` of a Cartesian and a Com task: finite differences of ``J v`` along ``v``."""
    stack = _stack(stack=[["Hand", "Com"]], Com={"type": "Com", "lambda": 0.1})
    model = robot("panda")
    ctl = AccelerationController(model, problem_from_dict(stack), DT)
    rng = np.random.default_rng(3)
    q = pin.neutral(model.model) + rng.uniform(-0.4, 0.4, model.nv)
    v = rng.uniform(-1.0, 1.0, model.nv)
    model.update(q, v)
    ctl.solve()
    eps = 1e-7
    for label in ("Hand", "Com"):
        rows = next(r for r in ctl._rows if r.task.label == label)
        model.update(q)
        rows.task.compute()
        jv = rows.task.J @ v
        model.update(model.integrate(q, v, eps))
        rows.task.compute()
        expected = (rows.task.J @ v - jv) / eps
        np.testing.assert_allclose(rows.drift, expected, atol=2e-5 * max(1, abs(expected).max()))


def test_a_target_is_reached_without_overshoot_and_the_limits_hold() -> None:
    session = _session(_stack())
    loop = session.loop
    hand = loop.controller.get_task("Hand")
    reference, _ = hand.get_pose_reference()
    goal = _moved(reference, [0.05, 0.05, -0.1])
    hand.set_pose_reference(goal)
    errors = []
    for _ in range(3000):
        loop.tick()
        errors.append(float(np.linalg.norm(hand.get_current_pose().translation - goal.translation)))
    assert errors[-1] < 1e-5, errors[-1]
    assert max(errors) <= errors[0] + 1e-6  # the PD never carries the hand away from the goal
    assert loop.stats.position_violations == loop.stats.velocity_violations == 0
    assert loop.stats.statuses == {"ok": 3000}


def test_the_torques_are_the_inverse_dynamics_and_their_limits_hold() -> None:
    """A reach on a Panda whose efforts are its gravity torques plus 10 N·m: with
    ``TorqueLimits`` every torque stays within them and the goal is still reached; without,
    the same motion exceeds them by 30 % (so the rows matter). ``τ`` is the tick's RNEA."""
    peaks = {}
    for limited in (True, False):
        constraints = ["JointLimits", "VelocityLimits"] + (["TorqueLimits"] if limited else [])
        stack = _stack(constraints=constraints, TorqueLimits={"type": "TorqueLimits"})
        model = robot("panda")
        gravity = pin.computeGeneralizedGravity(model.model, model.data, model.q)
        model.model.effortLimit[:] = np.abs(gravity) + 10.0
        ctl = AccelerationController(model, problem_from_dict(stack), DT)
        hand = ctl.get_task("Hand")
        hand.set_velocity_limits(0.3, 0.6)
        hand.set_acceleration_limits(5.0, 10.0)
        hand.set_jerk_limits(500.0, 1000.0)
        reference, _ = hand.get_pose_reference()
        goal = _moved(reference, [0.0, 0.1, -0.1])
        hand.set_pose_reference(goal)
        effort = np.asarray(model.model.effortLimit)
        q, v = model.q.copy(), np.zeros(model.nv)
        peak = 0.0
        for tick in range(1500):
            model.update(q, v)
            result = ctl.update(tick * DT, DT)
            assert result.ok, result.message
            tau = ctl.last_torque
            assert tau is not None
            expected = pin.rnea(model.model, model.data, q, v, ctl.last_acceleration)
            np.testing.assert_allclose(tau, expected, atol=1e-9)
            peak = max(peak, float(np.max(np.abs(tau) / effort)))
            v = result.x
            q = model.integrate(q, v, DT)
        model.update(q)
        assert np.linalg.norm(hand.get_current_pose().translation - goal.translation) < 1e-4
        peaks[limited] = peak
    assert peaks[True] <= 1.0 + 1e-6, peaks
    assert peaks[False] > 1.2, peaks


def test_a_joint_past_its_velocity_limit_is_braked_within_the_torque_limits() -> None:
    """A Panda arriving at 1.5× joint 1's velocity limit with 1 N·m of torque to spare: the
    bounds on the next velocity ask for more than the torques give, so the controller brakes
    (the fallback of a failed solve): every torque within its effort, the joint slowing."""
    stack = _stack(
        constraints=["VelocityLimits", "TorqueLimits"], TorqueLimits={"type": "TorqueLimits"}
    )
    model = robot("panda")
    gravity = pin.computeGeneralizedGravity(model.model, model.data, model.q)
    model.model.effortLimit[:] = np.abs(gravity) + 1.0
    effort = np.asarray(model.model.effortLimit)
    ctl = AccelerationController(model, problem_from_dict(stack), DT)
    q, v = model.q.copy(), np.zeros(model.nv)
    v[0] = 1.5 * model.model.velocityLimit[0]
    speeds, statuses = [], set()
    for tick in range(200):
        model.update(q, v)
        result = ctl.update(tick * DT, DT)
        statuses.add(result.status)
        assert np.all(np.abs(ctl.last_torque) <= effort * (1 + 1e-6)), ctl.last_torque / effort
        v = result.x
        q = model.integrate(q, v, DT)
        speeds.append(abs(v[0]))
    assert statuses & {"failed", "infeasible"}, statuses
    assert all(b <= a + 1e-9 for a, b in zip(speeds, speeds[1:], strict=False))
    assert speeds[-1] < speeds[0]


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_hot_swaps_between_ik_and_acceleration_move_no_joint_by_more_than_1_mrad(
    backend: str,
) -> None:
    """``ik`` → ``acceleration`` → ``ik`` → ``acceleration`` while the hand moves to a target;
    on MuJoCo the joints' servos become torque motors and back, in closed loop."""
    stack = _stack(targets={"Hand": {"position_offset": [0.1, 0.1, -0.15], "time": 2.0}})
    problem = problem_from_dict(stack, ROOT / "stacks" / "test.yaml")
    mujoco = backend == "mujoco"
    session = Session.build(problem, backend=backend, feedback=mujoco)
    loop = session.loop
    measured = session.backend.read
    q = [measured().q.copy()]
    swaps = {700: "acceleration", 1400: "ik", 1900: "acceleration"}
    for tick in range(3000):
        if tick in swaps:
            loop.load_controller(swaps[tick])
        loop.tick()
        q.append(measured().q.copy())
        if mujoco:
            assert session.backend._torque.engaged == (loop.controller.name == "acceleration")
    step = np.abs(np.diff(np.array(q), axis=0)).max(axis=1)
    for tick in swaps:
        assert step[tick - 3 : tick + 3].max() < 1e-3, (tick, step[tick - 3 : tick + 3])
    hand = loop.controller.get_task("Hand")
    reference, _ = hand.get_pose_reference()
    error = np.linalg.norm(hand.get_current_pose().translation - reference.translation)
    assert error < (2e-3 if mujoco else 1e-6), error
    assert loop.faults.count == 0, loop.faults.last


def test_what_the_acceleration_controller_cannot_do_yet_is_refused_by_name() -> None:
    pelvis = {"stack": [["Pelvis"]], "Pelvis": {"type": "Cartesian", "distal_link": "pelvis"}}
    with pytest.raises(CartesioError, match="floating-base robot .* needs its contacts"):
        AccelerationController(robot("g1"), problem_from_dict(pelvis), DT)
    relative = {"type": "Cartesian", "distal_link": "panda_hand_tcp", "base_link": "panda_link3"}
    with pytest.raises(CartesioError, match="world") as caught:
        AccelerationController(robot("panda"), problem_from_dict(_stack(Hand=relative)), DT)
    assert caught.value.key == "base_link" and caught.value.task == "Hand"
    gaze = {"type": "Gaze", "distal_link": "panda_hand_tcp"}
    with pytest.raises(CartesioError, match="Gaze task is not available"):
        AccelerationController(robot("panda"), problem_from_dict(_stack(Hand=gaze)), DT)
    torque = _stack(constraints=["TorqueLimits"], TorqueLimits={"type": "TorqueLimits"})
    with pytest.raises(CartesioError, match="it needs the 'acceleration' controller"):
        IkController(robot("panda"), problem_from_dict(torque), DT)
    with pytest.raises(CartesioError, match="lambda2"):
        problem_from_dict(_stack(Hand={**relative, "base_link": "world", "lambda2": 5.0}))


def test_lambda2_sets_the_derivative_gain_as_in_cartesios_plugin() -> None:
    """``K_p = lambda / dt²``; ``K_d = lambda2 / dt``, or ``2 √K_p`` (critically damped)."""
    hand = {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.04, "lambda2": 0.3}
    ctl = AccelerationController(robot("panda"), problem_from_dict(_stack(Hand=hand)), DT)
    gains = {r.task.label: (r.kp, r.kd) for r in ctl._rows}
    assert gains["Hand"] == pytest.approx((0.04 / DT**2, 0.3 / DT))
    assert gains["Postural"] == pytest.approx((0.01 / DT**2, 2 * np.sqrt(0.01) / DT))
    ctl.get_task("Postural").set_lambda(0.04)  # at run time, as on the IK
    postural = next(r for r in ctl._rows if r.task.label == "Postural")
    assert (postural.kp, postural.kd) == pytest.approx((0.04 / DT**2, 2 * np.sqrt(0.04) / DT))


def test_explicit_kp_and_kd_set_the_gains() -> None:
    """``kp`` [1/s²] and ``kd`` [1/s] instead of ``lambda`` and ``lambda2``, not with them."""
    hand = {"type": "Cartesian", "distal_link": "panda_hand_tcp", "kp": 400.0, "kd": 30.0}
    ctl = AccelerationController(robot("panda"), problem_from_dict(_stack(Hand=hand)), DT)
    rows = next(r for r in ctl._rows if r.task.label == "Hand")
    assert (rows.kp, rows.kd) == pytest.approx((400.0, 30.0))
    alone = {"type": "Cartesian", "distal_link": "panda_hand_tcp", "kp": 100.0}
    ctl = AccelerationController(robot("panda"), problem_from_dict(_stack(Hand=alone)), DT)
    rows = next(r for r in ctl._rows if r.task.label == "Hand")
    assert (rows.kp, rows.kd) == pytest.approx((100.0, 20.0))  # critically damped
    both = {**hand, "lambda": 0.1}
    with pytest.raises(CartesioError, match="give 'lambda' or 'kp', not both"):
        problem_from_dict(_stack(Hand=both))
    with pytest.raises(CartesioError, match="kd"):
        problem_from_dict(_stack(Hand={**alone, "kd": -1.0}))


def test_a_stack_names_its_controller() -> None:
    chosen = problem_from_dict({**_stack(), "controller": "acceleration"})
    assert Session.build(chosen).controller.name == "acceleration"
    assert Session.build(chosen, controller="ik").controller.name == "ik"
    typo = problem_from_dict({**_stack(), "controller": "acceleraton"}, ROOT / "stacks" / "t.yaml")
    with pytest.raises(CartesioError, match="unknown controller 'acceleraton'") as caught:
        Session.build(typo)
    assert "acceleration" in caught.value.suggestions and caught.value.file is not None
    with pytest.raises(CartesioError, match="controller's name") as bad:
        problem_from_dict({**_stack(), "controller": 3})
    assert bad.value.key == "controller"
