"""Run-time obstacles (add_obstacle, update_obstacle, remove_obstacle, get_safety): a Panda
in MuJoCo stopped by a sphere added mid-run and freed when it is removed (distances measured
by MuJoCo on its own geometry), the fast move path against a full rebuild, a controller swap,
and every bad input named (real Pinocchio, PIQP, coal and MuJoCo; no mocks)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import Obstacle
from cartesio_cli.runtime.commands import Command
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict
from cartesio_cli.stack.shapes import MAX_RUNTIME_OBSTACLES, obstacle_from_dict

SAFETY = 0.01  # m, the stack's distance_threshold
TABLE = {"name": "table", "type": "table", "size": [0.6, 0.8, 0.3], "fixed": True,
         "pose": [0.5, 0.0, 0.0]}  # fmt: skip
BALL = {"name": "ball", "type": "sphere", "radius": 0.04, "pose": [0.307, 0.0, 0.40]}


def _stack(collision: bool = True) -> dict[str, Any]:
    return {
        "robot": str(ROOT / "robots" / "panda.yaml"),
        "stack": [["Hand"], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits"] + (["Collision"] if collision else []),
        "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.05},
        "Postural": {"type": "Postural", "lambda": 0.01},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits", "bound_scaling": 0.5},
        "Collision": {
            "type": "CollisionConstraint",
            "distance_threshold": SAFETY,
            "max_pairs": 20,
            "bound_scaling": 0.1,
        },
        "scene": [TABLE],
    }


def _session(backend: str = "kinematic", collision: bool = True, **keys: Any) -> Session:
    stack = _stack(collision)
    stack["Collision"].update(keys)
    problem = problem_from_dict(stack, ROOT / "stacks" / "obstacles.yaml")
    return Session.build(problem, backend=backend)


def _call(session: Session, method: str, **args: Any) -> Any:
    return session.loop.execute(Command(method, None, args))


# --------------------------------------------------------------------------- in MuJoCo


def _mujoco_gap(session: Session, obstacle_bodies: list[str]) -> float:
    """The smallest distance MuJoCo measures between the robot's colliding geoms and those
    of ``obstacle_bodies`` (m; negative: penetration)."""
    import mujoco

    sim = session.simulation()
    model, data = sim.model, sim.data
    bodies = [model.body(name).id for name in obstacle_bodies]
    root = int(model.body_rootid[sim.base_body])
    robot = [
        g
        for g in range(model.ngeom)
        if int(model.body_rootid[model.geom_bodyid[g]]) == root and model.geom_contype[g]
    ]
    others = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies]
    fromto = np.zeros(6)
    return min(
        mujoco.mj_geomDistance(model, data, a, b, 0.5, fromto) for a in robot for b in others
    )


def _move_and_watch(session: Session, pose: pin.SE3, seconds: float, bodies: list[str]) -> float:
    """Go to ``pose`` along a ``seconds`` trajectory (robot speed: the position servos then
    track the commanded motion, which the constraint acts on), run 1 s more; the smallest
    MuJoCo distance to ``bodies`` seen (every 5 ticks)."""
    session.controller.get_task("Hand").set_waypoints([(seconds, pose)])
    gap = np.inf
    for tick in range(int((seconds + 1.0) / session.loop.dt)):
        session.step()
        if tick % 5 == 0:
            gap = min(gap, _mujoco_gap(session, bodies))
    return gap


@pytest.mark.slow
def test_a_sphere_added_mid_run_stops_the_hand_and_removing_it_lets_it_go_on() -> None:
    session = _session("mujoco")
    hand = session.controller.get_task("Hand")
    start = hand.get_current_pose()
    target = pin.SE3(start.rotation, start.translation + [0.0, 0.0, -0.15])
    ball = {**BALL, "radius": 0.06, "pose": list(target.translation)}  # around the target
    session.run(0.1)
    _call(session, "add_obstacle", shape=ball)
    ball_gap = _move_and_watch(session, target, 2.0, ["cartesio_obstacle_slot0"])
    report = _call(session, "get_safety")
    short = np.linalg.norm(hand.get_current_pose().translation - target.translation)
    assert ball_gap >= SAFETY - 1e-3, ball_gap  # MuJoCo's own geometry, not the capsules
    assert short > ball["radius"], short  # it stopped at the ball
    assert abs(report["pairs"][0]["distance"] - SAFETY) < 1e-3, report  # at the safety distance
    assert any("ball" in line and "Collision" in line for line in report["status"]), report
    assert report["obstacles"][0]["name"] == "ball"
    assert report["pairs"][0]["b"] == "ball" and report["pairs"][0]["held"]

    _call(session, "remove_obstacle", name="ball")  # it resumes: the target is reached
    for _ in range(1500):
        session.step()
    assert np.linalg.norm(hand.get_current_pose().translation - target.translation) < 2e-3
    assert not _call(session, "get_safety")["obstacles"]

    into = pin.SE3(start.rotation, target.translation + [0.0, 0.0, -0.2])  # into the table
    table_gap = _move_and_watch(session, into, 1.5, ["table"])
    closest = _call(session, "get_safety")["pairs"][0]
    assert table_gap >= SAFETY - 1e-3, table_gap  # it stopped at the table
    # ... at the safety distance of its capsules (which enclose the meshes MuJoCo measures)
    assert closest["b"] == "table" and abs(closest["distance"] - SAFETY) < 1e-3, closest


# --------------------------------------------------------------------------- kinematics

SHAPES = [
    {"name": "s", "type": "sphere", "radius": 0.05, "pose": [0.4, 0.1, 0.5]},
    {"name": "c", "type": "capsule", "radius": 0.03, "length": 0.2, "pose": [0.3, -0.2, 0.6]},
    {"name": "b", "type": "box", "size": [0.1, 0.2, 0.05], "pose": [0.5, 0.0, 0.7, 0, 0.3, 0]},
    {"name": "y", "type": "cylinder", "radius": 0.04, "length": 0.3, "pose": [0.2, 0.3, 0.4]},
    {"name": "p", "type": "plane", "pose": [0.0, 0.0, 0.1]},
]


def _pairs(session: Session) -> list[tuple[str, str, float]]:
    collision = session.controller.inequalities[0]  # type: ignore[attr-defined]
    session.robot.update(session.loop.q)
    collision.query.update()
    return sorted(collision.active_pairs())


def test_moving_obstacles_finds_the_same_pairs_as_adding_them_there() -> None:
    wide = {"influence_distance": 0.6, "max_pairs": 200}  # every shape near some link
    moved, fresh = _session(**wide), _session(**wide)
    for shape in SHAPES:
        _call(moved, "add_obstacle", shape=shape)
    offset = np.array([-0.05, 0.02, -0.08])
    for shape in SHAPES:
        pose = list(np.add(shape["pose"][:3], offset)) + list(shape["pose"][3:])
        _call(moved, "update_obstacle", name=shape["name"], pose=pose)
        _call(fresh, "add_obstacle", shape={**shape, "pose": pose})
    query = moved.controller.inequalities[0].query  # type: ignore[attr-defined]
    rebuilds = query.rebuilds
    a, b = _pairs(moved), _pairs(fresh)
    assert {p[1] for p in a} >= {s["name"] for s in SHAPES}  # every kind is compared
    assert [p[:2] for p in a] == [p[:2] for p in b]
    assert np.allclose([p[2] for p in a], [p[2] for p in b], atol=1e-12)
    assert query.rebuilds >= rebuilds  # a move may rebuild the Verlet list, never less


def test_obstacles_outlive_a_controller_swap_and_reach_the_new_controller() -> None:
    session = _session()
    _call(session, "add_obstacle", shape=BALL)
    _call(session, "load_controller", name="ik")
    assert [o.name for o in session.controller.get_obstacles()] == ["ball"]
    collision = session.controller.inequalities[0]  # type: ignore[attr-defined]
    assert [o.name for o in collision.obstacles] == ["table", "ball"]


def test_an_explicit_obstacles_list_keeps_run_time_obstacles_out() -> None:
    stack = _stack()
    stack["Collision"]["obstacles"] = ["table"]
    problem = problem_from_dict(stack, ROOT / "stacks" / "obstacles.yaml")
    session = Session.build(problem)
    _call(session, "add_obstacle", shape=BALL)
    collision = session.controller.inequalities[0]  # type: ignore[attr-defined]
    assert [o.name for o in collision.obstacles] == ["table"]


def test_the_shape_format_round_trips() -> None:
    for shape in SHAPES:
        obstacle = obstacle_from_dict(shape, "shape")
        again = obstacle_from_dict(
            __import__("cartesio_cli.stack.shapes", fromlist=["x"]).obstacle_to_dict(obstacle),
            "shape",
            unit=True,
        )
        assert isinstance(again, Obstacle)
        assert again.name == obstacle.name and again.kind == obstacle.kind
        assert np.allclose(again.position, obstacle.position)
        assert np.allclose(again.rotation, obstacle.rotation, atol=1e-12)
        assert (again.size, again.radius, again.length) == (
            obstacle.size,
            obstacle.radius,
            obstacle.length,
        )


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("method", "args", "words"),
    [
        ("add_obstacle", {"shape": {**BALL, "radius": None}}, "radius"),
        ("add_obstacle", {"shape": {"name": "b", "type": "sphere"}}, "needs 'radius'"),
        ("add_obstacle", {"shape": {**BALL, "type": "cone"}}, "type"),
        ("add_obstacle", {"shape": {**BALL, "radius": 1e6}}, "radius"),
        ("add_obstacle", {"shape": {**BALL, "radius": 1e-300, "length": 1}}, "takes no 'length'"),
        ("add_obstacle", {"shape": {**BALL, "pose": [float("nan"), 0, 0]}}, "finite"),
        ("add_obstacle", {"shape": {**BALL, "pose": [1e4, 0, 0]}}, "pose[0]"),
        ("add_obstacle", {"shape": {**BALL, "pose": [0, 0, 0, 2, 0, 0, 0]}}, "unit quaternion"),
        ("add_obstacle", {"shape": {**BALL, "colour": "red"}}, "unknown key 'colour'"),
        ("add_obstacle", {"shape": {**BALL, "name": "table"}}, "taken by the stack's scene"),
        ("add_obstacle", {"shape": BALL}, "exists already"),
        ("update_obstacle", {"name": "bal", "pose": [0, 0, 0]}, "unknown obstacle 'bal'"),
        ("update_obstacle", {"name": "ball", "pose": [0, 0]}, "3, 6 or 7 numbers"),
        ("remove_obstacle", {"name": "bal"}, "did you mean 'ball'"),
    ],
)  # fmt: skip
def test_bad_obstacle_commands_are_refused_by_name_and_the_loop_goes_on(
    method: str, args: dict[str, Any], words: str
) -> None:
    session = _session()
    _call(session, "add_obstacle", shape=BALL)
    with pytest.raises(CartesioError) as caught:
        _call(session, method, **args)
    assert words in caught.value.format()
    session.step()  # the loop goes on, with the ball still there
    assert [o.name for o in session.controller.get_obstacles()] == ["ball"]


def test_too_many_obstacles_are_refused() -> None:
    session = _session()
    for i in range(MAX_RUNTIME_OBSTACLES):
        _call(session, "add_obstacle", shape={**BALL, "name": f"ball{i}"})
    with pytest.raises(CartesioError, match="too many run-time obstacles"):
        _call(session, "add_obstacle", shape={**BALL, "name": "one_more"})
