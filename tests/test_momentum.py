"""The AngularMomentum task (cartesio_cli/tasks/momentum.py): its Jacobian and drift, its rows
on the velocity IK and its damping on the acceleration controller."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from conftest import ROOT, robot

from cartesio_cli.controllers.acceleration import AccelerationController
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.stack import problem_from_dict
from cartesio_cli.tasks.momentum import AngularMomentumTask

DT = 1e-3


def _panda(**momentum: Any) -> dict[str, Any]:
    return {
        "robot": str(ROOT / "robots" / "panda.yaml"),
        "stack": [["Momentum"], ["Postural"]],
        "Momentum": {"type": "AngularMomentum", **momentum},
        "Postural": {"type": "Postural", "lambda": 0.01},
    }


def _angular_momentum(model: Any, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    data = model.model.createData()
    return np.asarray(pin.computeCentroidalMomentum(model.model, data, q, v).angular)


def test_the_jacobian_is_the_momentum_and_the_drift_its_time_derivative() -> None:
    """``J v`` is Pinocchio's centroidal angular momentum; ``Ȧ v`` is the finite difference
    of ``A(q) v`` along ``v``."""
    model = robot("panda")
    ctl = IkController(model, problem_from_dict(_panda()), DT)
    task = ctl.task("Momentum")
    assert isinstance(task, AngularMomentumTask)
    rng = np.random.default_rng(5)
    q = pin.neutral(model.model) + rng.uniform(-0.5, 0.5, model.nv)
    v = rng.uniform(-1.0, 1.0, model.nv)
    model.update(q, v)
    task.compute()
    np.testing.assert_allclose(task.J @ v, _angular_momentum(model, q, v), atol=1e-12)
    jv = task.J @ v
    eps = 1e-7
    model.update(model.integrate(q, v, eps))
    task.compute()
    expected = (task.J @ v - jv) / eps
    model.update(q, v)
    np.testing.assert_allclose(task.drift(v), expected, atol=1e-5 * max(1.0, abs(expected).max()))


def test_on_the_velocity_ik_the_arm_takes_the_momentum_asked() -> None:
    model = robot("panda")
    ctl = IkController(model, problem_from_dict(_panda()), DT)
    task = ctl.task("Momentum")
    assert isinstance(task, AngularMomentumTask)
    task.reference[:] = [0.0, 0.0, 0.2]  # kg·m²/s about the vertical
    result = ctl.update(0.0, DT)
    assert result.ok
    np.testing.assert_allclose(_angular_momentum(model, model.q, result.x), [0, 0, 0.2], atol=1e-5)


def test_on_the_acceleration_controller_the_momentum_is_damped_at_kd() -> None:
    """A spinning arm, nothing else asked: ``L̇ = −K_d L``, so after 0.1 s at K_d = 20 /s
    the momentum is e⁻² of what it was."""
    model = robot("panda")
    ctl = AccelerationController(model, problem_from_dict(_panda(lambda2=0.02)), DT)
    q, v = model.q.copy(), np.zeros(model.nv)
    v[0] = 1.0  # the base joint spins the arm about z
    start = _angular_momentum(model, q, v)
    for tick in range(100):
        model.update(q, v)
        result = ctl.update(tick * DT, DT)
        assert result.ok
        v = result.x
        q = model.integrate(q, v, DT)
    # the discrete law of 1 ms steps: L_k = (1 − K_d dt)^k L_0 (≈ e⁻²)
    expected = start * 0.98**100
    tolerance = 5e-3 * np.linalg.norm(expected)  # 0.5 % of the momentum left
    np.testing.assert_allclose(_angular_momentum(model, q, v), expected, atol=tolerance)
