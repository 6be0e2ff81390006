"""Joint position and velocity limits hold over long runs chasing unreachable targets."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import controller, run

LIMITS = {
    "constraints": ["JointLimits", "VelocityLimits"],
    "JointLimits": {"type": "JointLimits"},
    "VelocityLimits": {"type": "VelocityLimits", "bound_scaling": 0.8},
}


def _checker(tol: float = 1e-9):  # type: ignore[no-untyped-def]
    seen = {"at_limit": 0, "fast": 0}

    def check(ctl, x):  # type: ignore[no-untyped-def]
        r = ctl.robot
        q_next = r.integrate(r.q, x, ctl.dt)
        ql = q_next[r.limited_q]
        assert np.all(ql >= r.q_lower[r.limited_v] - tol), "position limit violated"
        assert np.all(ql <= r.q_upper[r.limited_v] + tol), "position limit violated"
        assert np.all(np.abs(x) <= 0.8 * r.v_max + tol), "velocity limit violated"
        seen["at_limit"] += int(
            np.any(np.minimum(ql - r.q_lower[r.limited_v], r.q_upper[r.limited_v] - ql) < 1e-4)
        )
        seen["fast"] += int(np.any(np.abs(x) > 0.8 * r.v_max - 1e-6))

    return check, seen


def test_panda_chasing_an_unreachable_target_for_10000_ticks() -> None:
    stack = {
        "stack": [["Reach"], ["Postural"]],
        "Reach": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.1},
        "Postural": {"type": "Postural", "lambda": 0.01},
        **LIMITS,
    }
    ctl = controller("panda", stack)
    reach = ctl.task("Reach")
    reach.reference = pin.SE3(
        pin.rpy.rpyToMatrix(np.array([2.0, 0.5, 1.0])), np.array([2, 1.5, -1.0])
    )
    check, seen = _checker()
    run(ctl, 10_000, check)
    # The test means something only if the limits were actually reached and pressed on.
    assert seen["at_limit"] > 1000 and seen["fast"] > 10
    assert reach.error_norm() > 1.0  # still unreachable


def test_centauro_arms_chasing_unreachable_targets_with_wheels_held() -> None:
    stack = {
        "stack": [["W1", "W2", "W3", "W4"], ["LeftArm", "RightArm"], ["Postural"]],
        **{f"W{i}": {"type": "Cartesian", "distal_link": f"contact_{i}"} for i in range(1, 5)},
        "LeftArm": {"type": "Cartesian", "distal_link": "arm1_8", "lambda": 0.1},
        "RightArm": {"type": "Cartesian", "distal_link": "arm2_8", "lambda": 0.1},
        "Postural": {"type": "Postural", "lambda": 0.01},
        **LIMITS,
    }
    ctl = controller("centauro", stack)
    wheels = [ctl.robot.frame_pose(f"contact_{i}") for i in range(1, 5)]
    for label, y in (("LeftArm", 1.5), ("RightArm", -1.5)):
        task = ctl.task(label)
        task.reference = pin.SE3(np.eye(3), np.array([1.5, y, 1.5]))
    check, seen = _checker()
    run(ctl, 3000, check)
    assert seen["at_limit"] > 100
    # Held to first order every tick; what remains is the curvature of a velocity-limited
    # whole-body motion integrated over 1 ms (micrometres), corrected at the next tick.
    for i, before in enumerate(wheels, start=1):
        after = ctl.robot.frame_pose(f"contact_{i}")
        assert np.linalg.norm(after.translation - before.translation) < 1e-5
