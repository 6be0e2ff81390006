"""Singularities and joint-limit margins, as MoveIt Servo handles them (issue #17 item 4).

A Cartesian task with ``lower_singularity_threshold`` / ``hard_stop_singularity_threshold``
slows down and stops its motion toward a singularity of its Jacobian, never the motion away;
``JointLimits`` with a ``margin`` stops joints that far short of their limits.
"""

from __future__ import annotations

import copy
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_HAND_STACK, ROOT, controller, robot, run

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.stack import load_problem
from cartesio_cli.tasks.limits import JointLimitsConstraint
from cartesio_cli.tasks.singularity import (
    SingularityGuard,
    chain_columns,
    condition_number,
    condition_number_rate,
    link_jacobian_at,
    singularity_scale,
    toward_singularity,
)

# MoveIt Servo's default thresholds.
LOWER, HARD_STOP = 17.0, 30.0
THRESHOLDS = {"lower_singularity_threshold": LOWER, "hard_stop_singularity_threshold": HARD_STOP}
HAND = "panda_hand_tcp"


def _kappa(J: np.ndarray) -> float:
    return condition_number(np.linalg.svd(J, compute_uv=False))


def _panda(hand: dict[str, Any] | None = None, **stack: Any) -> IkController:
    """The shared Panda stack (Hand above a posture, joint and velocity limits), edited."""
    spec = copy.deepcopy(PANDA_HAND_STACK)
    spec["Hand"].update(hand or {})
    spec.update(stack)
    return controller("panda", spec)


def _guard(ctl: IkController) -> SingularityGuard:
    guard = ctl.task("Hand").velocity_guard
    assert isinstance(guard, SingularityGuard)
    return guard


# --------------------------------------------------------------------------- the maths


@pytest.mark.parametrize("shape", [(6, 7), (3, 7), (2, 5)])
def test_the_condition_number_rate_matches_finite_differences(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        J, dJ = rng.normal(size=shape), rng.normal(size=shape)
        U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
        h = 1e-6
        numeric = (_kappa(J + h * dJ) - _kappa(J - h * dJ)) / (2 * h)
        rate = condition_number_rate(U, sigma, Vt, dJ)
        assert rate == pytest.approx(numeric, rel=1e-5, abs=1e-6)
        assert toward_singularity(U, sigma, Vt, dJ) == (1 if rate >= 0 else -1)


def test_the_scale_ramps_from_the_lower_threshold_to_the_hard_stop() -> None:
    assert singularity_scale(5.0, LOWER, HARD_STOP) == 1.0
    assert singularity_scale(LOWER, LOWER, HARD_STOP) == 1.0
    assert singularity_scale(23.5, LOWER, HARD_STOP) == pytest.approx(0.5)
    assert singularity_scale(HARD_STOP, LOWER, HARD_STOP) == 0.0
    assert singularity_scale(1e9, LOWER, HARD_STOP) == 0.0


def test_the_task_jacobian_and_its_chain_on_a_separate_data() -> None:
    panda = robot("panda")
    hand, link3 = panda.frame_id(HAND), panda.frame_id("panda_link3")
    for base in (-1, link3):
        jacobian_at = link_jacobian_at(panda, panda.model.createData(), hand, base)
        np.testing.assert_allclose(jacobian_at(panda.q), panda.jacobian(hand, base), atol=1e-12)
    assert chain_columns(panda, hand, -1, None).tolist() == list(range(7))
    # Joints 1-3 move the hand and panda_link3 together: they are not in the relative chain.
    assert chain_columns(panda, hand, link3, None).tolist() == [3, 4, 5, 6]
    mask = np.ones(panda.nv, dtype=bool)
    mask[6] = False
    assert chain_columns(panda, hand, -1, mask).tolist() == list(range(6))


def test_the_direction_toward_the_singularity_matches_the_kinematics() -> None:
    ctl = _panda(THRESHOLDS)
    r = ctl.robot
    q = r.q_home.copy()
    q[[1, 3, 5]] = [0.356, -1.0, 1.81]  # the arm nearly stretched: κ ≈ 26
    r.update(q)
    ctl.solve()
    guard = _guard(ctl)
    J = guard._J.copy()
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    assert LOWER < condition_number(sigma) < HARD_STOP
    data, hand = r.model.createData(), r.frame_id(HAND)

    def jacobian(t: float) -> np.ndarray:
        """The hand's Jacobian with the joints moved by t along v_r (on the real kinematics)."""
        moved = pin.integrate(r.model, q, t * Vt[-1])
        return pin.computeFrameJacobian(r.model, data, moved, hand, pin.LOCAL_WORLD_ALIGNED)

    h = 1e-5
    numeric_dJ = (jacobian(h) - jacobian(-h)) / (2 * h)
    dJ = guard.jacobian_derivative(J, Vt[-1])
    np.testing.assert_allclose(dJ, numeric_dJ, atol=1e-5 * np.abs(numeric_dJ).max())
    numeric_rate = (_kappa(jacobian(h)) - _kappa(jacobian(-h))) / (2 * h)
    assert abs(numeric_rate) > 1.0  # κ does change along v_r here: the sign means something
    assert condition_number_rate(U, sigma, Vt, dJ) == pytest.approx(numeric_rate, rel=1e-4)
    # The chosen sign of u_r is the one along which κ grows (joints along J⁺u = v_r / σ_r).
    sign = toward_singularity(U, sigma, Vt, dJ)
    assert _kappa(jacobian(1e-3 * sign)) > _kappa(J) > _kappa(jacobian(-1e-3 * sign))


# --------------------------------------------------------------------------- singularities


def _stretch(hand: dict[str, Any]) -> tuple[IkController, np.ndarray, list[str | None]]:
    """The hand sent 2 m out along the arm (shoulder to hand), far outside the workspace:
    the condition number of the hand's Jacobian and the task's status at every tick."""
    ctl = _panda(hand)
    task, r = ctl.task("Hand"), ctl.robot
    shoulder = r.frame_pose("panda_link2").translation
    along = task.reference.translation - shoulder
    task.reference = pin.SE3(
        task.reference.rotation, shoulder + 2.0 * along / np.linalg.norm(along)
    )
    kappa: list[float] = []
    status: list[str | None] = []

    def measure(ctl: IkController, x: np.ndarray) -> None:
        kappa.append(_kappa(r.jacobian(r.frame_id(HAND), -1)))
        status.append(task.safety_status())

    run(ctl, 3000, measure)
    return ctl, np.array(kappa), status


def test_a_stretched_arm_stops_at_the_hard_stop_and_can_back_out() -> None:
    _, free, free_status = _stretch({})
    # Without the thresholds the arm runs into the singularity: the test can fail.
    assert free.max() > 10 * HARD_STOP and not any(free_status)
    ctl, kappa, status = _stretch(THRESHOLDS)
    # The rule acts on the state at the start of each period: it stops the arm within the
    # period in which κ crosses the hard stop, so κ overshoots by at most one period of the
    # free motion near the threshold (the velocity limits bound it).
    near = (free[:-1] > LOWER) & (free[:-1] < 2 * HARD_STOP)
    one_period = np.abs(np.diff(free))[near].max()
    assert one_period < 1.0
    assert kappa.max() <= HARD_STOP + one_period
    assert kappa[0] < LOWER and kappa[-1] > HARD_STOP - 0.5  # it went all the way to the stop
    assert any(s and "slowed to" in s for s in status)
    last = status[-1] or ""
    assert last.startswith(
        "Hand: stopped at a singularity (condition number 30."
    ) and last.endswith("≥ 30)"), last
    assert status[0] is None
    # Away from the singularity is never blocked: back to a reachable pose.
    task = ctl.task("Hand")
    start = robot("panda").frame_pose(HAND)  # at home, where both runs started
    task.reference = pin.SE3(start.rotation, start.translation + [0.0, 0.05, -0.05])
    run(ctl, 2000)
    assert task.error_norm() < 1e-6 and task.safety_status() is None


def test_a_task_without_the_thresholds_has_no_guard() -> None:
    ctl = _panda()
    assert ctl.task("Hand").velocity_guard is None
    assert ctl.task("Postural").velocity_guard is None


def test_selected_rows_are_guarded_on_their_own_jacobian() -> None:
    ctl = _panda({"indices": [0, 1, 2], **THRESHOLDS})
    ctl.solve()
    guard, r = _guard(ctl), ctl.robot
    position = r.jacobian(r.frame_id(HAND), -1)[:3]
    assert guard.kappa == pytest.approx(_kappa(position), rel=1e-12)


# --------------------------------------------------------------------------- joint-limit margins

MARGIN = 0.1  # rad


def _posture_stack(margin: float) -> dict[str, Any]:
    return {
        "stack": [["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits"],
        "Postural": {"type": "Postural", "lambda": 0.05},
        "JointLimits": {"type": "JointLimits", "margin": margin},
        "VelocityLimits": {"type": "VelocityLimits"},
    }


def _limits(ctl: IkController) -> JointLimitsConstraint:
    (limits,) = [b for b in ctl.bounds if isinstance(b, JointLimitsConstraint)]
    return limits


def test_a_posture_beyond_a_limit_stops_the_joint_at_the_margin() -> None:
    ctl = controller("panda", _posture_stack(MARGIN))
    r, limits = ctl.robot, _limits(ctl)
    j4, j6 = r.dof_index("panda_joint4"), r.dof_index("panda_joint6")
    upper4, lower6 = r.q_upper[j4] - MARGIN, r.q_lower[j6] + MARGIN
    reference = r.q.copy()
    reference[j4] = r.q_upper[j4] + 0.5  # beyond the URDF limit
    reference[j6] = r.q_lower[j6] - 0.5
    ctl.task("Postural").reference = reference
    seen: list[tuple[float, float]] = []
    statuses: list[str | None] = []

    def check(ctl: IkController, x: np.ndarray) -> None:
        q_next = r.integrate(r.q, x, ctl.dt)
        seen.append((q_next[j4], q_next[j6]))
        statuses.append(limits.safety_status())

    q = run(ctl, 3000, check)
    path = np.array(seen)
    # Never beyond the shrunk limit (to rounding), and at it in the end: within 1 µrad.
    assert path[:, 0].max() <= upper4 + 1e-12 and path[:, 1].min() >= lower6 - 1e-12
    assert abs(q[j4] - upper4) < 1e-6 and abs(q[j6] - lower6) < 1e-6
    assert statuses[0] is None  # far from the limits at the start
    assert statuses[-1] == "JointLimits: panda_joint4, panda_joint6 held at their limit margins"


def test_a_joint_started_inside_the_margin_is_not_pushed_and_can_move_out() -> None:
    ctl = controller("panda", _posture_stack(MARGIN))
    r, limits = ctl.robot, _limits(ctl)
    j4 = r.dof_index("panda_joint4")
    q0 = r.q.copy()
    q0[j4] = r.q_upper[j4] - MARGIN / 2  # inside the margin, within the URDF limit
    r.update(q0)
    posture = ctl.task("Postural")
    reference = q0.copy()
    reference[j4] = r.q_upper[j4] + 0.5  # pulled further toward the limit
    posture.reference = reference
    seen: list[float] = []

    def bounds_hold(ctl: IkController, x: np.ndarray) -> None:
        lb, ub = np.full(r.nv, -np.inf), np.full(r.nv, np.inf)
        limits.apply(lb, ub, ctl.dt)
        assert np.all(lb <= ub)
        seen.append(r.integrate(r.q, x, ctl.dt)[j4])

    run(ctl, 500, bounds_hold)
    # Not one step further toward the limit, and no jump back out either: it stays put.
    assert max(seen) <= q0[j4] + 1e-12 and min(seen) >= q0[j4] - 1e-9
    assert limits.safety_status() == "JointLimits: panda_joint4 held at its limit margin"
    reference[j4] = r.q_upper[j4] - 1.0  # now away from the limit
    q = run(ctl, 2000, bounds_hold)
    assert abs(q[j4] - reference[j4]) < 1e-6 and limits.safety_status() is None


def test_the_status_lists_a_few_joints_then_counts_the_others() -> None:
    ctl = controller("panda", _posture_stack(0.05))
    r = ctl.robot
    ctl.task("Postural").reference = r.q_upper + 0.3
    run(ctl, 3000)
    assert _limits(ctl).safety_status() == (
        "JointLimits: panda_joint1, panda_joint2, panda_joint3 and 4 more held at their "
        "limit margins"
    )


def test_without_a_margin_the_limits_are_the_urdfs() -> None:
    ctl = controller("panda", _posture_stack(0.0))
    r = ctl.robot
    j4 = r.dof_index("panda_joint4")
    reference = r.q.copy()
    reference[j4] = r.q_upper[j4] + 0.5
    ctl.task("Postural").reference = reference
    q = run(ctl, 3000)
    assert abs(q[j4] - r.q_upper[j4]) < 1e-6
    assert _limits(ctl).safety_status() == "JointLimits: panda_joint4 held at its limit"


# --------------------------------------------------------------------------- bad input


def _error(tmp_path: Path, hand: str = "", limits: str = "") -> CartesioError:
    stack = tmp_path / "bad.yaml"
    stack.write_text(
        f"robot: {ROOT / 'robots' / 'panda.yaml'}\nstack:\n  - [Hand]\n"
        "constraints: [JointLimits]\n"
        f"Hand:\n  type: Cartesian\n  distal_link: {HAND}\n{textwrap.indent(hand, '  ')}"
        f"JointLimits:\n  type: JointLimits\n{textwrap.indent(limits, '  ')}"
    )
    with pytest.raises(CartesioError) as info:
        IkController(robot("panda"), load_problem(stack), 1e-3)
    return info.value


LOW, HARD = "lower_singularity_threshold", "hard_stop_singularity_threshold"


@pytest.mark.parametrize(
    ("hand", "limits", "task", "key", "words"),
    [
        (f"{LOW}: .inf\n{HARD}: 30\n", "", "Hand", LOW, "must be a finite number in (1, 1e+06]"),
        (f"{LOW}: 17\n{HARD}: .nan\n", "", "Hand", HARD, "must be a finite number in (1, 1e+06]"),
        (f"{LOW}: 1\n{HARD}: 30\n", "", "Hand", LOW, "must be a finite number in (1, 1e+06]"),
        (f"{LOW}: 0.5\n{HARD}: 30\n", "", "Hand", LOW, "must be a finite number in (1, 1e+06]"),
        (f"{LOW}: 17\n{HARD}: -3\n", "", "Hand", HARD, "must be a finite number in (1, 1e+06]"),
        (f"{LOW}: 17\n{HARD}: true\n", "", "Hand", HARD, "must be a finite number"),
        (f"{LOW}: 30\n{HARD}: 17\n", "", "Hand", LOW, "(30) must be smaller than"),
        (f"{LOW}: 30\n{HARD}: 30\n", "", "Hand", LOW, "(30) must be smaller than"),
        (f"{LOW}: 17\n", "", "Hand", LOW, f"needs {HARD} too"),
        (f"{HARD}: 30\n", "", "Hand", HARD, f"needs {LOW} too"),
        (
            f"base_link: panda_link3\n{LOW}: 17\n{HARD}: 30\n",
            "",
            "Hand",
            LOW,
            "the task's 6 rows are moved by 4 joints only",
        ),
        ("", "margin: 1.6\n", "JointLimits", "margin", "half the range of joint 'panda_joint4'"),
        ("", "margin: -0.1\n", "JointLimits", "margin", "must be a finite number in [0, 3.14159]"),
        ("", "margin: .nan\n", "JointLimits", "margin", "must be a finite number in [0, 3.14159]"),
    ],
)
def test_bad_input_gets_a_clear_error(
    tmp_path: Path, hand: str, limits: str, task: str, key: str, words: str
) -> None:
    error = _error(tmp_path, hand, limits)
    text = error.format()
    assert words in text and f"key '{key}'" in text and f"task '{task}'" in text, text
    assert "bad.yaml:" in text and error.line is not None, text


def test_relative_tasks_keep_their_guard_through_a_base_change() -> None:
    ctl = _panda(THRESHOLDS)
    task = ctl.task("Hand")
    task.set_base("panda_link1")
    guard = _guard(ctl)
    assert guard.columns.tolist() == [1, 2, 3, 4, 5, 6]
    ctl.solve()
    r = ctl.robot
    relative = r.jacobian(r.frame_id(HAND), r.frame_id("panda_link1"))[:, 1:]
    assert guard.kappa == pytest.approx(_kappa(relative), rel=1e-12)
    with pytest.raises(CartesioError, match="moved by 4 joints only"):
        task.set_base("panda_link3")
    assert task.base_link == "panda_link1" and task.velocity_guard is guard  # unchanged
