"""The fast per-tick paths (issue #16) compute what the plain formulas say.

Tasks fill their level's rows in place (a full-row task's ``J`` *is* its level's ``A``), a
Cartesian task reads the model's and its reference's arrays in place, the relative Jacobian
is one spatial transform, and the hierarchy's ``ε I`` regularisation and null spaces take
shortcuts: each is checked here against the textbook expression it replaces.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, controller, robot, run
from scipy.linalg import lapack, null_space

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.solver import HierarchicalQp, LevelProblem
from cartesio_cli.tasks.base import Task
from cartesio_cli.tasks.subtask import Subtask

# CENTAURO with every kind of row selection: full rows, a row subset, disabled joints, a
# subtask of a stacked parent, a Com and a posture without the floating base.
STACK = {
    "stack": [["Wheel1", "Wheel2"], ["Left", "LeftZ", "Pelvis", "Com", "Right"], ["Postural"]],
    "constraints": ["JointLimits", "VelocityLimits"],
    "Wheel1": {"type": "Cartesian", "distal_link": "contact_1", "lambda": 0.1},
    "Wheel2": {"type": "Cartesian", "distal_link": "contact_2", "base_link": "pelvis"},
    "Left": {"type": "Cartesian", "distal_link": "arm1_8", "lambda": 0.05},
    "LeftZ": {"type": "Subtask", "task": "Left", "indices": [2], "lambda": 0.2},
    "Pelvis": {"type": "Cartesian", "distal_link": "pelvis", "indices": [3, 4, 5]},
    "Com": {"type": "Com", "lambda": 0.05, "indices": [0, 1]},
    "Right": {
        "type": "Cartesian",
        "distal_link": "arm2_8",
        "base_link": "pelvis",
        "lambda": 0.05,
        "orientation_gain": 0.5,
        "disabled_joints": ["torso_yaw"],
    },
    "Postural": {"type": "Postural", "lambda": 0.01},
    "JointLimits": {"type": "JointLimits"},
    "VelocityLimits": {"type": "VelocityLimits"},
}
DT = 1e-3


def _moved(pose: pin.SE3, dp: list[float]) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.05, 0.2) @ pose.rotation, pose.translation + dp)


def _centauro() -> IkController:
    ctl = controller("centauro", STACK, DT)
    for label, dp in (("Left", [0.05, 0.0, -0.1]), ("Right", [0.0, 0.05, -0.1])):
        task: Any = ctl.task(label)
        task.reference = _moved(task.reference, dp)
    return ctl


def _expected_rows(task: Task) -> tuple[np.ndarray, np.ndarray]:
    """``A = J[rows]`` (masked joints zeroed) and ``b = v_ff + λ/dt gains e`` on those rows."""
    A = task.J[task.rows].copy()
    if task.column_mask is not None:
        A[:, ~task.column_mask] = 0.0
    b = task.v_ff[task.rows] + task.lambda_ / DT * task.gains[task.rows] * task.e[task.rows]
    return A, b


def test_every_task_fills_its_level_rows_as_the_formula_says() -> None:
    ctl = _centauro()
    for _ in range(3):
        run(ctl, 40)
        ctl.robot.update(ctl.robot.q)
        ctl.solve()
        for buffer in ctl._buffers:
            for task, rows in zip(buffer.tasks, buffer.slices, strict=True):
                A, b = _expected_rows(task)
                np.testing.assert_allclose(buffer.problem.A[rows], A, rtol=0, atol=1e-15)
                np.testing.assert_allclose(buffer.problem.b[rows], b, rtol=1e-14, atol=1e-15)
                np.testing.assert_array_equal(buffer.problem.w[rows], task.weights)
    tasks = ctl.tasks
    assert tasks["Wheel1"].J is tasks["Wheel1"].A  # full rows, every joint: filled in place
    assert tasks["Pelvis"].J is not tasks["Pelvis"].A  # a row subset
    assert tasks["Right"].J is not tasks["Right"].A  # a disabled joint
    left, sub = tasks["Left"], tasks["LeftZ"]
    assert isinstance(sub, Subtask) and sub.J is left.J and sub.e is left.e


def test_a_deactivated_task_weighs_nothing_and_its_new_weights_count() -> None:
    ctl = _centauro()
    handle = ctl.get_task("Right")
    run(ctl, 5)
    level = ctl._buffers[1]
    rows = level.slices[level.tasks.index(ctl.task("Right"))]
    handle.set_active(False)
    run(ctl, 1)
    assert not level.problem.w[rows].any()
    handle.set_active(True)
    handle.set_weight([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    run(ctl, 1)
    np.testing.assert_array_equal(level.problem.w[rows], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])


def test_a_cartesian_error_follows_its_reference_replaced_or_changed_in_place() -> None:
    ctl = _centauro()
    task: Any = ctl.task("Left")
    robot_model = ctl.robot

    def expected() -> np.ndarray:
        pose = robot_model.frame_pose("arm1_8")
        rotation = pin.log3(task.reference.rotation @ pose.rotation.T)
        return np.r_[task.reference.translation - pose.translation, rotation]

    task.compute()
    np.testing.assert_allclose(task.e, expected(), atol=1e-15)
    task.reference.translation = task.reference.translation + [0.0, 0.0, 0.01]  # in place
    task.compute()
    np.testing.assert_allclose(task.e, expected(), atol=1e-15)
    task.reference = _moved(task.reference, [0.01, 0.0, 0.0])  # a new object
    task.compute()
    np.testing.assert_allclose(task.e, expected(), atol=1e-15)
    q = robot_model.q.copy()
    q[7:] += 0.05
    robot_model.update(q)  # the model's arrays are read in place
    task.compute()
    np.testing.assert_allclose(task.e, expected(), atol=1e-15)


@pytest.mark.parametrize(
    ("distal", "base"),
    [("arm1_8", "pelvis"), ("contact_1", "world"), ("pelvis", "contact_2"), ("arm2_8", "arm1_8")],
)
def test_the_relative_jacobian_is_the_derivative_of_the_relative_pose(
    distal: str, base: str
) -> None:
    model = robot("centauro")
    rng = np.random.default_rng(7)
    q = pin.randomConfiguration(model.model, -np.ones(model.nq), np.ones(model.nq))
    q[7:] = np.clip(q[7:], model.model.lowerPositionLimit[7:], model.model.upperPositionLimit[7:])
    v = rng.standard_normal(model.nv)
    d, b = model.frame_id(distal), model.frame_id(base)
    model.update(q)
    J = model.jacobian(d, b)
    before = model.pose(d, b)
    h = 1e-7
    model.update(pin.integrate(model.model, q, v * h))
    after = model.pose(d, b)
    linear = (after.translation - before.translation) / h
    angular = pin.log3(after.rotation @ before.rotation.T) / h
    np.testing.assert_allclose(J @ v, np.r_[linear, angular], atol=1e-5 * (1 + np.abs(v).sum()))


def test_a_fixed_base_robots_root_link_is_the_world() -> None:
    panda = robot("panda")
    root, hand = panda.frame_id("panda_link0"), panda.frame_id("panda_hand_tcp")
    q = panda.q_home.copy()
    q[:4] += 0.3
    panda.update(q)
    assert panda.is_world(root) and panda.is_world(-1) and not panda.is_world(hand)
    np.testing.assert_array_equal(panda.jacobian(hand, root), panda.jacobian(hand, -1))
    assert panda.pose(hand, root) == panda.pose(hand, -1)
    centauro = robot("centauro")
    assert not centauro.is_world(centauro.frame_id("pelvis"))  # on the floating base


def _random_hierarchy(
    rng: np.random.Generator, n: int
) -> tuple[list[LevelProblem], np.ndarray, np.ndarray]:
    rows = (4, 3, n)
    levels = [
        LevelProblem(rng.standard_normal((m, n)), rng.standard_normal(m), rng.uniform(0.5, 2, m))
        for m in rows
    ]
    levels[1].A[2] = levels[1].A[0] + levels[0].A[1]  # rank deficient, partly fixed above
    levels[1].w[1] = 0.0  # an inactive row
    return levels, -1e3 * np.ones(n), 1e3 * np.ones(n)


def _reference_solve(levels: list[LevelProblem], eps: float) -> np.ndarray:
    """The hierarchy by explicit null-space projectors (SVD), with ``ε‖x‖²`` at each level."""
    n = levels[0].A.shape[1]
    x, null = np.zeros(n), np.eye(n)
    for level in levels:
        W = np.diag(level.w)
        AN = level.A @ null
        H = AN.T @ W @ AN + eps * np.eye(null.shape[1])
        g = AN.T @ W @ (level.A @ x - level.b) + eps * null.T @ x
        x = x + null @ np.linalg.solve(H, -g)
        fixed = AN[level.w > 0]
        basis = null_space(fixed, rcond=1e-9)
        null = null @ basis
        if null.shape[1] == 0:
            break
    return x


def test_the_hierarchy_matches_an_explicit_null_space_solve() -> None:
    rng = np.random.default_rng(3)
    levels, lb, ub = _random_hierarchy(rng, 9)
    result = HierarchicalQp(9, regularization=1e-4).solve(levels, lb, ub)
    assert result.level_status == ["closed-form"] * 3
    np.testing.assert_allclose(result.x, _reference_solve(levels, 1e-4), atol=1e-9)


def test_the_eps_identity_shortcut_matches_an_explicit_regulariser() -> None:
    rng = np.random.default_rng(4)
    levels, lb, ub = _random_hierarchy(rng, 8)
    eps = 1e-3
    solver = HierarchicalQp(8, regularization=eps)
    shortcut = solver.solve(levels, lb, ub).x
    # The same cost through the general path: ε (AᵀWA) with A = I, W = 1, b = 0.
    explicit = LevelProblem(np.eye(8), np.zeros(8), np.ones(8))
    general = solver.solve(levels, lb, ub, regularizer=explicit).x
    np.testing.assert_allclose(shortcut, general, atol=1e-9)


def test_a_shrunk_null_space_is_orthonormal_and_the_complete_qrs() -> None:
    rng = np.random.default_rng(5)
    solver = HierarchicalQp(7)
    AN = rng.standard_normal((3, 7))
    AN = np.vstack([AN, AN[0] - 2 * AN[2]])  # rank 3 of 4 rows
    null = solver._shrink_null_space(None, AN, np.ones(4))
    assert null.shape == (7, 4)
    np.testing.assert_allclose(null.T @ null, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(AN @ null, 0.0, atol=1e-13)
    qr, _, tau, _, _ = lapack.dgeqp3(np.asfortranarray(AN.T))
    square = np.zeros((7, 7), order="F")
    square[:, :4] = qr[:, :4]
    complete, _, _ = lapack.dorgqr(square, tau)
    np.testing.assert_allclose(null, complete[:, 3:], atol=1e-14)
    repeated = AN[:3].repeat(3, axis=0)[:7]  # 7 rows of rank 3
    assert solver._shrink_null_space(None, repeated, np.ones(7)).shape == (7, 4)
    full = rng.standard_normal((8, 7))  # every direction fixed
    assert solver._shrink_null_space(None, full, np.ones(8)).shape == (7, 0)


@pytest.mark.parametrize("stack", ["centauro", "g1_handover", "centauro_wheeled"])
def test_the_live_row_is_the_snapshots_row(stack: str) -> None:
    """The control process writes each tick's row straight from the loop
    (``RowEncoder.encode_live``): it must be, to the bit, the row of the tick's snapshot,
    with tasks moving, one in velocity mode, one disabled, one in another base link."""
    from cartesio_cli.record.layout import RowEncoder, StringTable, layout_for
    from cartesio_cli.runtime.snapshot import take_snapshot, task_frames
    from cartesio_cli.session import Session

    session = Session.build(ROOT / "stacks" / f"{stack}.yaml")
    loop = session.loop
    ci = loop.controller
    handles = [ci.get_task(n) for n in ci.get_task_list()]
    movable = [h for h in handles if hasattr(h, "get_distal_link")]
    moving, streaming, switched, disabled = movable[-4:]
    reference, _ = moving.get_pose_reference()
    moving.set_pose_reference(_moved(reference, [0.02, 0.0, 0.01]))
    streaming.set_control_mode("velocity")
    streaming.set_velocity_reference(np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.1]))
    if hasattr(switched, "set_base_link") and switched.get_base_link() == "world":
        switched.set_base_link(next(h.get_distal_link() for h in movable if h is not switched))
    disabled.set_control_mode("disabled")
    frames = task_frames(loop)
    for _ in range(20):
        loop.tick()
    snapshot = take_snapshot(loop, loop.last_compute_time, frames, 12.5)
    assert snapshot.tasks[moving.name].state == "reaching"
    layout = layout_for(loop, snapshot)
    encoder = RowEncoder(layout, StringTable(lambda code, text: None))
    expected, live = np.full(layout.width, np.nan), np.full(layout.width, np.nan)
    encoder.encode(snapshot, 12.5, expected)
    encoder.encode_live(loop, 12.5, live)
    assert not np.isnan(live).any()
    np.testing.assert_array_equal(live, expected)
