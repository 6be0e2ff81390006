"""CollisionConstraint and CollisionTask: the rows' Jacobian, the velocity damper keeping real
robots apart (distances measured independently with coal), CartesI/O's plugin format, and
the errors (real Pinocchio, PIQP and coal; no mocks)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, controller, robot

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import CapsuleModel, capsule_model
from cartesio_cli.stack import load_problem, problem_from_dict
from cartesio_cli.tasks.collision import damper_lower_bounds

PANDA = str(ROOT / "robots" / "panda.yaml")
CENTAURO = str(ROOT / "robots" / "centauro.yaml")
TABLE = {"name": "table", "type": "table", "size": [0.6, 0.8, 0.3], "fixed": True,
         "pose": [0.5, 0.0, 0.0]}  # fmt: skip
ARMS = ["arm[12]_[1-6]", "ball[12]"]


def _coal_capsule(capsules: CapsuleModel, link: str) -> tuple[Any, Any]:
    """The link's capsule as a coal shape at its current world pose."""
    capsule = capsules.capsule(link)
    pose = capsules.robot.frame_pose(link)
    a, b = pose.act(np.array(capsule.a)), pose.act(np.array(capsule.b))
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(np.eye(3)[int(np.argmin(np.abs(z)))], z)
    x /= np.linalg.norm(x)
    frame = coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), 0.5 * (a + b))
    return coal.Capsule(capsule.radius, length), frame


def _coal(shape_a: Any, pose_a: Any, shape_b: Any, pose_b: Any) -> float:
    return float(
        coal.distance(
            shape_a, pose_a, shape_b, pose_b, coal.DistanceRequest(), coal.DistanceResult()
        )
    )


def _run(ctl: IkController, ticks: int, measure: Any, every: int = 10) -> float:
    """Run on the kinematic model; the smallest ``measure()`` seen (every ``every`` ticks)."""
    r, q, smallest = ctl.robot, ctl.robot.q.copy(), np.inf
    for tick in range(ticks):
        r.update(q)
        result = ctl.solve()
        assert result.ok, result.message
        q = r.integrate(q, result.x, ctl.dt)
        if tick % every == 0 or tick == ticks - 1:
            r.update(q)
            smallest = min(smallest, measure())
    return smallest


def _collision(**keys: Any) -> dict[str, Any]:
    return {"type": "CollisionConstraint", "distance_threshold": 0.01, "max_pairs": 20, **keys}


# --------------------------------------------------------------------------- the rows


def test_the_distance_rows_match_finite_differences() -> None:
    stack = {
        "stack": [["Postural"]],
        "constraints": ["Collision"],
        "Postural": {"type": "Postural"},
        "Collision": _collision(
            detection_threshold=0.3,
            max_pairs=200,
            environment=[
                {"name": "ball", "type": "sphere", "radius": 0.1, "pose": [0.6, 0.3, 0.9]},
                {"name": "slab", "type": "box", "size": [0.4, 0.4, 0.05], "pose": [0.7, 0, 0.6]},
                {"name": "floor", "type": "plane", "pose": [0, 0, 0.3]},
            ],
        ),
    }
    ctl = controller("centauro", stack)
    constraint = ctl.inequalities[0]
    model = ctl.robot
    rng = np.random.default_rng(5)
    q = pin.integrate(model.model, model.q_home, rng.normal(scale=0.2, size=model.nv))
    model.update(q)
    active = constraint.query.update()
    assert active.count > 20 and {"ball", "slab", "floor"} <= {b for _, b in active.names()}
    rows = constraint.query.jacobian_rows(np.zeros((200, model.nv))).copy()
    names, before = (
        active.names(),
        dict(zip(active.names(), active.distance[: active.count], strict=True)),
    )
    for _ in range(3):
        v, eps = rng.normal(size=model.nv), 1e-6
        distances = []
        for sign in (1, -1):
            model.update(pin.integrate(model.model, q, sign * eps * v))
            found = constraint.query.update()
            distances.append(dict(zip(found.names(), found.distance[: found.count], strict=True)))
        for k, pair in enumerate(names):
            if pair in distances[0] and pair in distances[1]:
                slope = (distances[0][pair] - distances[1][pair]) / (2 * eps)
                assert rows[k] @ v == pytest.approx(slope, abs=1e-4, rel=1e-3), pair
    assert set(before) == set(names)


def test_the_damper_bound_is_cartesios() -> None:
    d = np.array([0.05, 0.011, 0.01, 0.0, -0.02])
    bound = damper_lower_bounds(d.copy(), 0.01, 0.1 / 0.001)
    assert np.allclose(bound, [-4.0, -0.1, 0.0, 0.0, 0.0])  # inside d_s: no closer, v = 0 ok


# --------------------------------------------------------------------------- behaviour


def _panda_stack(collision: bool) -> dict[str, Any]:
    return {
        "robot": PANDA,
        "stack": [["Hand"], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits"] + (["Collision"] if collision else []),
        "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.1},
        "Postural": {"type": "Postural", "lambda": 0.01},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
        "Collision": _collision(bound_scaling=0.1),
        "scene": [TABLE],
    }


def _panda_into_the_table(collision: bool) -> float:
    """The smallest coal distance of the Panda's capsules to the table, hand sent into it."""
    table = coal.Box(0.6, 0.8, 0.3), coal.Transform3s(np.eye(3), np.array([0.5, 0.0, 0.15]))
    ctl = IkController(robot("panda"), problem_from_dict(_panda_stack(collision)), 1e-3)
    capsules = capsule_model(ctl.robot)  # the shapes the constraint uses
    moving = [link for link in capsules.links if capsules.moves(capsules.index[link])]
    target = ctl.robot.frame_pose("panda_hand_tcp")
    target.translation[2] = 0.05  # 25 cm into the table top
    ctl.task("Hand").reference = target

    def nearest() -> float:
        return min(_coal(*_coal_capsule(capsules, link), *table) for link in moving)

    return _run(ctl, 2500, nearest)


def test_a_panda_pushed_into_a_table_stops_at_the_safety_distance() -> None:
    low = _panda_into_the_table(collision=True)
    assert low >= 0.01 - 1e-3  # d_s − 1 mm, measured by coal on the same shapes
    assert low < 0.012  # and it did get there: it stopped, it was not kept away
    assert _panda_into_the_table(collision=False) < -0.1  # without: through the table


def _g1_hands_into_the_torso(damping: float) -> tuple[float, float, float]:
    """G1 (its shipped stack and velocity bounds, at 500 Hz) with both hands sent, in the
    torso's frame, into its middle, the constraint on the torso–hand pairs: the smallest
    capsule distance, the share of arm-joint velocities that reversed from one tick to the
    next over the last 250 ticks, and the fastest arm joint then (rad/s)."""
    stack = yaml.safe_load((ROOT / "stacks" / "g1.yaml").read_text())
    stack["robot"] = str(ROOT / "robots" / "g1.yaml")
    stack.pop("targets")
    stack["constraints"].append("Collision")
    stack["Collision"] = _collision(
        distance_threshold=0.02,
        detection_threshold=0.1,
        pairs=[["torso_link", "left_rubber_hand"], ["torso_link", "right_rubber_hand"]],
    )
    stack["solver_options"] = {"damping": damping}
    ctl = IkController(robot("g1"), problem_from_dict(stack), 1.0 / 500)
    r = ctl.robot
    for task, side in (("LeftHand", 1.0), ("RightHand", -1.0)):
        hand = ctl.task(task)
        hand.set_base("torso_link")  # as behaviors/handover.py holds the box
        hand.reference = pin.SE3(np.eye(3), np.array([0.0, 0.05 * side, 0.15]))  # its middle
    collision = ctl.inequalities[0]
    arm = [r.dof_index(j) for j in r.joint_names if re.search("shoulder|elbow|wrist", j)]
    q, nearest, velocities = r.q.copy(), np.inf, []
    for _ in range(1000):
        r.update(q)
        result = ctl.solve()
        q = r.integrate(q, result.x, ctl.dt)
        velocities.append(result.x[arm])
        nearest = min([nearest, *(d for _, _, d in collision.active_pairs())])
    last = np.array(velocities[-250:])
    reversed_share = float((np.sign(last[1:]) * np.sign(last[:-1]) < 0).mean())
    return nearest, reversed_share, float(np.abs(last).max())


def test_a_hand_pushed_into_the_torso_is_held_not_driven_between_its_bounds() -> None:
    nearest, reversed_share, fastest = _g1_hands_into_the_torso(damping=1e-3)  # the default
    assert nearest >= 0.02 - 1e-3, nearest  # d_s − 1 mm on the constraint's own capsules
    assert reversed_share < 0.05 and fastest < 2.0, (reversed_share, fastest)
    # Without the Levenberg–Marquardt damping the unreachable targets drive the arms from
    # one velocity bound to the other every tick, and the first-order rows then let the
    # capsules through their safety distance.
    nearest, reversed_share, fastest = _g1_hands_into_the_torso(damping=0.0)
    assert reversed_share > 0.5 and fastest > 10.0, (reversed_share, fastest)
    assert nearest < 0.02 - 5e-3, nearest


def _centauro_stack(collision: bool) -> dict[str, Any]:
    wheel = {"type": "Cartesian", "lambda": 0.1}
    return {
        "stack": [
            ["Wheel1", "Wheel2", "Wheel3", "Wheel4", "Pelvis"],
            ["LeftArm", "RightArm"],
            ["Postural"],
        ],
        "constraints": ["JointLimits", "VelocityLimits"] + (["Collision"] if collision else []),
        **{f"Wheel{i}": {**wheel, "distal_link": f"contact_{i}"} for i in range(1, 5)},
        "Pelvis": {"type": "Cartesian", "distal_link": "pelvis", "lambda": 0.1},
        "LeftArm": {
            "type": "Cartesian",
            "distal_link": "arm1_8",
            "indices": [0, 1, 2],
            "lambda": 0.05,
        },  # fmt: skip
        "RightArm": {
            "type": "Cartesian",
            "distal_link": "arm2_8",
            "indices": [0, 1, 2],
            "lambda": 0.05,
        },  # fmt: skip
        "Postural": {"type": "Postural", "lambda": 0.01, "weight": 0.01},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
        "Collision": _collision(
            distance_threshold=0.02, detection_threshold=0.1, max_pairs=30, whitelist=ARMS
        ),
    }


def _hands_through_each_other(collision: bool) -> tuple[float, float]:
    """CENTAURO's hands sent to each other's place: the smallest coal distance between the
    two arms' capsules, and how far the level above (wheels, pelvis) moved."""
    ctl = controller("centauro", _centauro_stack(collision))
    r = ctl.robot
    capsules = capsule_model(r)
    left = [link for link in capsules.links if link.startswith(("arm1_", "ball1"))]
    right = [link for link in capsules.links if link.startswith(("arm2_", "ball2"))]
    hands = r.frame_pose("arm1_8").translation.copy(), r.frame_pose("arm2_8").translation
    for task, other in (("LeftArm", hands[1]), ("RightArm", hands[0])):
        target = r.frame_pose(ctl.task(task).spec.distal_link or "")
        target.translation[:] = other + [0.05, 0.0, 0.0]  # the other hand's place
        ctl.task(task).reference = target
    above = {f: r.frame_pose(f) for f in ("contact_1", "contact_2", "contact_3", "contact_4")}
    above["pelvis"] = r.frame_pose("pelvis")
    moved = [0.0]

    def nearest() -> float:
        for frame, pose in above.items():
            error = pin.log6(pose.actInv(r.frame_pose(frame))).vector
            moved[0] = max(moved[0], float(np.linalg.norm(error)))
        shapes = {link: _coal_capsule(capsules, link) for link in left + right}
        return min(_coal(*shapes[a], *shapes[b]) for a in left for b in right)

    return _run(ctl, 3000, nearest, every=20), moved[0]


def test_centauro_hands_commanded_through_each_other_stay_apart() -> None:
    low, moved = _hands_through_each_other(collision=True)
    assert low >= 0.02 - 1e-3  # d_s − 1 mm, measured by coal
    assert moved < 1e-6  # the level above the hands is not disturbed
    low, moved = _hands_through_each_other(collision=False)
    assert low < 0.0 and moved < 1e-6  # without the constraint the arms go through


def test_the_soft_task_pushes_near_pairs_back_out() -> None:
    stack = {
        "robot": PANDA,
        "stack": [["Avoid"], ["Postural"]],
        "Avoid": {
            "type": "CollisionTask",
            "lambda": 0.05,
            "distance_threshold": 0.01,
            "influence_distance": 0.12,
            "obstacles": ["ball"],
            "environment": [
                {"name": "ball", "type": "sphere", "radius": 0.05, "pose": [0.4, 0.0, 0.45]}
            ],
        },  # fmt: skip
        "Postural": {"type": "Postural", "lambda": 0.0},
    }
    ctl = IkController(robot("panda"), problem_from_dict(stack), 1e-3)
    task = ctl.task("Avoid")
    ctl.robot.update(ctl.robot.q)
    task.compute()
    start = min(d for _, _, d in task.active_pairs())
    assert start < 0.12
    _run(ctl, 1500, lambda: 0.0, every=1500)
    task.compute()
    assert min((d for _, _, d in task.active_pairs()), default=1.0) > start + 0.03


def test_a_stack_without_collision_avoidance_passes_no_rows() -> None:
    ctl = controller("panda", {**_panda_stack(False), "scene": []})
    calls: list[Any] = []
    solve = ctl.solver.solve

    def spy(*args: Any, **kw: Any) -> Any:
        calls.append(args[3:6])
        return solve(*args, **kw)

    ctl.solver.solve = spy  # type: ignore[method-assign]
    ctl.solve()
    assert ctl.inequalities == [] and calls == [(None, None, None)]


# --------------------------------------------------------------------------- the format


def test_a_stack_in_cartesios_plugin_format_loads_unchanged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = tmp_path / "panda_capsules" / "urdf"
    package.mkdir(parents=True)
    (package / "panda_capsule.urdf").write_text(
        textwrap.dedent("""\
        <robot name="panda_capsules">
          <link name="panda_link5"><collision><origin xyz="0 0 -0.1"/>
            <geometry><cylinder radius="0.06" length="0.2"/></geometry></collision></link>
          <link name="panda_hand"><collision>
            <geometry><capsule radius="0.05" length="0.1"/></geometry></collision></link>
        </robot>
        """)
    )
    (tmp_path / "panda_capsules" / "panda_capsule.srdf").write_text(
        '<robot name="p"><disable_collisions link1="panda_link1" link2="panda_hand"/></robot>'
    )
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    stack = tmp_path / "stack.yaml"
    stack.write_text(
        textwrap.dedent(f"""\
        robot: {PANDA}
        stack:
          - [Hand]
        constraints: [JointLimits, Collision]
        JointLimits:
          type: JointLimits
        Collision:
          type: CollisionConstraint
          lib_name: libcartesio_collision_support.so
          bound_scaling: 0.1
          distance_threshold: 0.01
          detection_threshold: 0.10
          max_pairs: 10
          collision_urdf_path: $(rospack find panda_capsules)/urdf/panda_capsule.urdf
          collision_srdf_path: $(rospack find panda_capsules)/panda_capsule.srdf
          pairs:
            - [panda_hand, panda_link5]
        Hand:
          type: Cartesian
          distal_link: panda_hand_tcp
        """)
    )
    problem = load_problem(stack)
    assert any("lib_name" in w for w in problem.warnings)  # accepted and ignored
    ctl = IkController(robot("panda"), problem, 1e-3)
    constraint = ctl.inequalities[0]
    assert (constraint.safety, constraint.influence, constraint.max_pairs) == (0.01, 0.1, 10)
    assert constraint.capsules.links == ["panda_link5", "panda_hand"]  # the given geometry
    hand = constraint.capsules.capsule("panda_hand")
    assert hand.radius == pytest.approx(0.05, abs=1e-6) and hand.length == pytest.approx(0.1)
    assert constraint.pairs == [(0, 1)]
    assert frozenset(("panda_link1", "panda_hand")) in constraint.capsules.disabled
    assert ("Collision", "CollisionConstraint") in ctl.hierarchy().inequalities


# --------------------------------------------------------------------------- errors


def _error(tmp_path: Path, collision: str, extra: str = "") -> CartesioError:
    stack = tmp_path / "bad.yaml"
    stack.write_text(
        f"robot: {PANDA}\nstack:\n  - [Hand]\nconstraints: [Collision]\n"
        "Hand: {type: Cartesian, distal_link: panda_hand_tcp}\n"
        f"Collision:\n  type: CollisionConstraint\n{textwrap.indent(collision, '  ')}{extra}"
    )
    with pytest.raises(CartesioError) as info:
        IkController(robot("panda"), load_problem(stack), 1e-3)
    return info.value


@pytest.mark.parametrize(
    ("keys", "key", "words"),
    [
        ("distance_threshold: -0.01\n", "distance_threshold", "safety distance d_s, m) must be"),
        ("distance_threshold: 1.0e-300\n", "distance_threshold", "in [0.0001, 1]"),
        ("distance_threshold: 10000\n", "distance_threshold", "in [0.0001, 1]"),
        (
            "distance_threshold: 0.01\ndetection_threshold: 0.005\n",
            "detection_threshold",
            "must exceed distance_threshold",
        ),
        (
            "influence_distance: 0.001\ndistance_threshold: 0.01\n",
            "influence_distance",
            "must exceed",
        ),
        ("influence_distance: 0.1\ndetection_threshold: 0.1\n", "detection_threshold", "once"),
        ("max_pairs: 5000\n", "max_pairs", "an integer in [1, 1000]"),
        ("max_pairs: 0\n", "max_pairs", "an integer in [1, 1000]"),
        ("bound_scaling: 0\n", "bound_scaling", "in (0, 1]"),
        ("pairs: [[panda_hnad, panda_link1]]\n", "pairs", "unknown link 'panda_hnad'"),
        ("whitelist: [panda_link9]\n", "whitelist", "unknown link 'panda_link9'"),
        ("blacklist: [panda_hand_tcp]\n", "blacklist", "has no collision geometry"),
        ("pairs: [[panda_link7, panda_link8]]\n", "pairs", "has no collision geometry"),
        ("pairs: [[panda_hand, panda_leftfinger]]\n", "pairs", "on one rigid body"),
        ("pairs: [panda_hand]\n", "pairs", "must be a [link, link] pair"),
        ("whitelist: ['arm(']\n", "whitelist", "bad link pattern"),
        ("obstacles: [tabel]\n", "obstacles", "unknown obstacle 'tabel'"),
        ("environment: [{name: b, type: sphere}]\n", "environment", "a sphere needs 'radius'"),
        (
            "environment: [{name: b, type: cube, size: [1, 1, 1]}]\n",
            "environment",
            "must be one of box, sphere",
        ),
        (
            "environment: [{name: b, type: box, size: [1, 1, 1], pose: [0, 0]}]\n",
            "environment",
            "pose must have 3, 6 or 7 numbers",
        ),
        ("collision_urdf_path: /no/such.urdf\n", "collision_urdf_path", "file not found"),
        ("distance_treshold: 0.01\n", "distance_treshold", "did you mean 'distance_threshold'"),
    ],
)
def test_bad_input_gets_a_clear_error(tmp_path: Path, keys: str, key: str, words: str) -> None:
    error = _error(tmp_path, keys, "scene: [{name: table, type: table, fixed: true}]\n")
    text = error.format()
    assert words in text and f"key '{key}'" in text and "task 'Collision'" in text, text
    assert "bad.yaml:" in text and error.line is not None, text


def test_a_constraint_in_a_level_is_refused_where_it_is_written() -> None:
    with pytest.raises(CartesioError, match="is a constraint: list it under 'constraints'"):
        controller("panda", {"stack": [["C"]], "C": _collision()})
