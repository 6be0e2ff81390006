"""The hierarchy on real Pinocchio + PIQP, checked against independent least-squares maths."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import controller, run

from cartesio_cli.solver import HierarchicalQp, LevelProblem

EPS = 1e-6  # the default regularisation


def _ee_position(lam: float = 0.05) -> dict:
    return {
        "type": "Cartesian",
        "distal_link": "panda_hand_tcp",
        "indices": [0, 1, 2],
        "lambda": lam,
    }


def _stack(levels: list[list[str]], **tasks: dict) -> dict:
    return {"stack": levels, **tasks}


def _move(task, offset) -> None:  # type: ignore[no-untyped-def]
    task.reference = pin.SE3(task.reference.rotation, task.reference.translation + offset)


def _regularised_ls(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.solve(A.T @ A + EPS * np.eye(A.shape[1]), A.T @ b)


def _constrained_ls(A: np.ndarray, b: np.ndarray, C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """min ‖Ax − b‖² + ε‖x‖² s.t. Cx = d, by the KKT system (least squares for dependent C)."""
    n = A.shape[1]
    kkt = np.block([[A.T @ A + EPS * np.eye(n), C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    sol = np.linalg.lstsq(kkt, np.r_[A.T @ b, d], rcond=None)[0]
    return sol[:n]


CONFLICT = _stack(
    [["Reach"], ["Elbow"]],
    Reach=_ee_position(),
    # Level 2 wants the same hand elsewhere *and* the elbow moving: it conflicts with level 1.
    Elbow={"type": "Cartesian", "distal_link": "panda_link4", "lambda": 0.05},
)


def test_level_two_only_uses_the_null_space_of_level_one() -> None:
    ctl = controller("panda", CONFLICT)
    _move(ctl.task("Reach"), [0.1, -0.1, 0.05])
    _move(ctl.task("Elbow"), [0.0, 0.3, -0.3])
    ctl.robot.update(ctl.robot.q)
    x = ctl.solve().x
    reach, elbow = ctl.task("Reach"), ctl.task("Elbow")
    x1 = _regularised_ls(reach.A, reach.b)
    x_expected = _constrained_ls(elbow.A, elbow.b, reach.A, reach.A @ x1)
    np.testing.assert_allclose(reach.A @ x, reach.A @ x1, atol=1e-9)
    np.testing.assert_allclose(x, x_expected, atol=1e-7)
    # The conflict is real: level 2 alone would do something else with the hand.
    assert np.linalg.norm(reach.A @ _regularised_ls(elbow.A, elbow.b) - reach.A @ x1) > 1e-2


def test_level_one_converges_exactly_as_if_alone() -> None:
    """Every tick the level-1 task velocity is λe/dt, as when level 1 is alone.

    The error therefore decays as (1 − λ)^k in both runs; they differ only by the
    curvature of the kinematics (second order in the step), while level 2 moves the arm.
    """
    lam = 0.01
    alone = controller("panda", _stack([["Reach"]], Reach=_ee_position(lam)))
    slow_elbow = {**CONFLICT["Elbow"], "lambda": lam}
    stacked = controller("panda", {**CONFLICT, "Reach": _ee_position(lam), "Elbow": slow_elbow})
    for ctl in (alone, stacked):
        _move(ctl.task("Reach"), [0.01, -0.01, 0.005])
    _move(stacked.task("Elbow"), [0.0, 0.05, -0.05])
    errors: dict[int, list[float]] = {id(alone): [], id(stacked): []}

    def log(ctl, x):  # type: ignore[no-untyped-def]
        reach = ctl.task("Reach")
        # What it asks, up to the ε-regularisation (1e-6 against JJᵀ ~ 1e-2).
        np.testing.assert_allclose(reach.A @ x, reach.b, rtol=1e-3, atol=1e-9)
        errors[id(ctl)].append(np.linalg.norm(reach.e[:3]))

    q_alone = run(alone, 2000, log)
    q_stacked = run(stacked, 2000, log)
    e0 = errors[id(alone)][0]
    decay = e0 * (1 - lam) ** np.arange(2000)
    np.testing.assert_allclose(errors[id(alone)], decay, atol=2e-3 * e0)
    np.testing.assert_allclose(errors[id(stacked)], decay, atol=2e-3 * e0)
    assert errors[id(stacked)][-1] < 1e-9 + e0 * (1 - lam) ** 1999 * 1.01  # converged
    assert np.linalg.norm(q_alone - q_stacked) > 1e-2  # ...while level 2 moved the arm


def test_weights_inside_a_level_follow_the_weighted_least_squares_closed_form() -> None:
    stack = _stack(
        [["A", "B"]],
        A={**_ee_position(), "weight": 1.0},
        B={**_ee_position(), "weight": [3.0, 3.0, 0.5]},
    )
    ctl = controller("panda", stack)
    p0 = ctl.task("A").reference.translation.copy()
    _move(ctl.task("A"), [0.1, 0.0, 0.0])
    _move(ctl.task("B"), [0.0, 0.1, 0.1])
    ctl.robot.update(ctl.robot.q)
    x = ctl.solve().x
    a, b = ctl.task("A"), ctl.task("B")
    P = a.A.T @ np.diag(a.weights) @ a.A + b.A.T @ np.diag(b.weights) @ b.A + EPS * np.eye(7)
    expected = np.linalg.solve(P, a.A.T @ (a.weights * a.b) + b.A.T @ (b.weights * b.b))
    np.testing.assert_allclose(x, expected, atol=1e-8)
    # At convergence the hand sits at the weighted mean of the two targets, axis by axis.
    run(ctl, 3000)
    hand = ctl.robot.frame_pose("panda_hand_tcp").translation
    targets = np.array([p0 + [0.1, 0, 0], p0 + [0, 0.1, 0.1]])
    w = np.array([[1.0, 1.0, 1.0], [3.0, 3.0, 0.5]])
    np.testing.assert_allclose(hand, (w * targets).sum(0) / w.sum(0), atol=1e-4)


def test_rank_deficient_and_duplicated_levels_are_solved() -> None:
    stack = _stack(
        [["Reach", "Again"], ["Pose"]],
        Reach=_ee_position(),
        Again=_ee_position(),  # the same rows twice: a rank-deficient level
        Pose={"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.05},
    )
    ctl = controller("panda", stack)
    for label in ("Reach", "Again"):
        _move(ctl.task(label), [0.05, 0.05, 0.0])
    run(ctl, 1500)
    assert ctl.task("Reach").error_norm() < 1e-6
    assert np.all(np.isfinite(ctl.robot.q))


def test_a_failed_solve_returns_zero_velocity_never_nan() -> None:
    ctl = controller("panda", _stack([["Reach"]], Reach=_ee_position()))
    ctl.task("Reach").reference.translation = np.array([np.nan, 0.0, 0.0])
    ctl.robot.update(ctl.robot.q)
    result = ctl.solve()
    assert result.status == "failed" and "level 0" in result.message
    assert np.all(result.x == 0.0)


def test_infeasible_equality_constraints_give_a_clear_status() -> None:
    solver = HierarchicalQp(2)
    # x0 = 2 is wanted as a hard equality, but the bounds say |x| <= 1.
    level = LevelProblem(np.array([[1.0, 0.0]]), np.array([2.0]), np.array([1.0]))
    result = solver.solve([level], -np.ones(2), np.ones(2), hard_first_level=True)
    assert result.status == "infeasible" and "equality" in result.message
    assert np.all(result.x == 0.0)


@pytest.mark.parametrize("back_end", ["piqp", "daqp"])
def test_active_bounds_go_through_the_qp_back_end(back_end: str) -> None:
    solver = HierarchicalQp(3, back_end=back_end)
    top = LevelProblem(np.array([[1.0, 1.0, 0.0]]), np.array([3.0]), np.array([1.0]))
    below = LevelProblem(np.eye(3), np.array([0.0, 0.0, 5.0]), np.ones(3))
    lb, ub = -np.ones(3), np.array([1.0, 1.0, 2.0])
    result = solver.solve([top, below], lb, ub)
    assert result.ok and result.level_status[0] != "closed-form"
    np.testing.assert_allclose(result.x, [1.0, 1.0, 2.0], atol=1e-6)
