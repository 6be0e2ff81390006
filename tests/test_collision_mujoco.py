"""Issue #17's acceptance runs of the collision constraint, judged in MuJoCo.

The simulator gets the URDF's collision meshes (``mujoco.collision: {default: mesh,
self_collision: true}`` in a copy of the robot file): the geometry the constraint's capsules
are fitted to and enclose, colliding with itself. Distances are MuJoCo's own
(``mj_geomDistance`` between the geoms of the constrained link pairs, on the measured state),
contacts MuJoCo's contact list. The stacks are the shipped ones with a ``CollisionConstraint``
appended to their ``constraints:`` (written to ``tmp_path``); the IK runs open loop at 500 Hz
(MuJoCo steps 1 ms), as the behaviours do.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from behaviour_outcomes import check_handover, check_pick_box
from conftest import ROOT

from cartesio_cli.session import Session

mujoco = pytest.importorskip("mujoco")

RATE = 500.0  # Hz, the behaviours' control rate
D_S = 0.02  # m, the safety distance of the acceptance runs
TOLERANCE = 1e-3  # m below d_s the measured distance may come (the acceptance's 1 mm)
HAND_SPEED = 0.2  # m/s, the speed limit of the hands' reference filter


# --------------------------------------------------------------------------- set-up


def robot_file(tmp_path: Path, name: str) -> Path:
    """robots/<name>.yaml with MuJoCo colliding the URDF's collision meshes, also with the
    robot itself; the capsule cache copied along (the capsules depend on the URDF only)."""
    data = yaml.safe_load((ROOT / "robots" / f"{name}.yaml").read_text())
    data["mujoco"]["collision"] = {"default": "mesh", "self_collision": True}
    if "srdf" in data and "://" not in data["srdf"]:
        data["srdf"] = str(ROOT / "robots" / data["srdf"])
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    cache = ROOT / "robots" / f"{name}.collision.json"
    if cache.exists():
        shutil.copy(cache, tmp_path / cache.name)
    return path


def stack_file(
    tmp_path: Path,
    stack: str,
    robot: Path,
    collision: dict[str, Any] | None,
    name: str = "stack.yaml",
    velocity_scaling: float | None = None,
) -> Path:
    """stacks/<stack> on ``robot`` (its ``targets:`` dropped), with ``collision`` appended to
    its constraints as ``Collision`` (none when ``collision`` is None)."""
    data = yaml.safe_load((ROOT / "stacks" / stack).read_text())
    data["robot"] = str(robot)
    data.pop("targets", None)
    if collision is not None:
        data["constraints"] = [*data.get("constraints", []), "Collision"]
        data["Collision"] = {"type": "CollisionConstraint", **collision}
    if velocity_scaling is not None:
        data["VelocityLimits"]["bound_scaling"] = velocity_scaling
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def constrained_pairs(session: Session) -> list[tuple[str, str]]:
    """The link pairs of the session's collision constraint."""
    constraint = session.loop.controller.inequalities[0]  # type: ignore[attr-defined]
    links = constraint.capsules.links
    return [(links[i], links[j]) for i, j in constraint.pairs]


@dataclass
class Meter:
    """Each tick, in MuJoCo: the smallest distance between the geoms of the link pairs
    ``pairs`` (MuJoCo bodies are the URDF links), and the contacts between such bodies."""

    model: Any
    data: Any
    pairs: list[tuple[str, str]]
    nearest: float = np.inf
    nearest_pair: tuple[str, str] | None = None
    contacts: set[tuple[str, str]] = field(default_factory=set)

    def __post_init__(self) -> None:
        m = self.model
        geoms: dict[int, list[int]] = {}
        for g in range(m.ngeom):
            if m.geom_contype[g] or m.geom_conaffinity[g]:  # colliding geoms only
                geoms.setdefault(int(m.geom_bodyid[g]), []).append(g)
        body = {m.body(b).name: b for b in range(m.nbody)}
        self.geom_pairs = [
            (a, b, ga, gb)
            for a, b in self.pairs
            for ga in geoms.get(body[a], [])
            for gb in geoms.get(body[b], [])
        ]
        self.bodies = {frozenset((body[a], body[b])): (a, b) for a, b in self.pairs}
        self.scratch = mujoco.MjData(m)
        self.fromto = np.zeros(6)

    def __call__(self) -> None:
        m, d, scratch = self.model, self.data, self.scratch
        scratch.qpos[:] = d.qpos  # the state now (d's geoms are a step old)
        mujoco.mj_kinematics(m, scratch)
        for a, b, ga, gb in self.geom_pairs:
            gap = mujoco.mj_geomDistance(m, scratch, ga, gb, 0.2, self.fromto)
            if gap < self.nearest:
                self.nearest, self.nearest_pair = float(gap), (a, b)
        for contact in d.contact[: d.ncon]:
            key = frozenset((int(m.geom_bodyid[contact.geom1]), int(m.geom_bodyid[contact.geom2])))
            if key in self.bodies:
                self.contacts.add(self.bodies[key])


# --------------------------------------------------------------------------- CENTAURO

CENTAURO_COLLISION = {
    "distance_threshold": D_S,
    "detection_threshold": 0.1,
    "max_pairs": 40,
    "whitelist": ["arm[12]_[1-6]", "ball[12]"],  # every default pair with an arm link
}
WHEELS = ("contact_1", "contact_2", "contact_3", "contact_4")  # level 0: the four wheels
# The arms' velocity bounds, as a fraction of the URDF's: the shipped stack's. The constraint
# holds the distance of the commanded motion; MuJoCo's position servos lag it by kv/kp = 30 ms.
# Blocked by each other, the hands slide past: the lag puts the balls' meshes closer than
# commanded (19.2 mm against the capsules' 20.0; 18.3 mm without the solver's damping, which
# stops the joints from banging between their bounds, 30.8 mm at a fifth of this speed).
CENTAURO_JOINT_SPEED = 0.5
# Hand references that collide if the hands go straight to them: each hand down past the
# outside of its front knee, or to the other hand's place.
MOTIONS = {
    "through the front legs": {"LeftArm": (0.45, 0.45, 0.45), "RightArm": (0.45, -0.45, 0.45)},
    "through each other": {"LeftArm": (0.55, -0.26, 1.05), "RightArm": (0.55, 0.26, 1.05)},
}


@dataclass
class Run:
    """What a run measured: MuJoCo's nearest distance and contacts over the constrained
    pairs, how far the level-0 frames moved in the IK (m), how far the wheels moved in
    MuJoCo (m), and the IK's own smallest capsule distance (m, with the constraint)."""

    nearest: float
    nearest_pair: tuple[str, str] | None
    contacts: set[tuple[str, str]]
    level0_drift: float
    wheel_drift: float
    capsules: float


def centauro_run(
    tmp_path: Path, goals: dict[str, tuple[float, ...]], collision: bool, seconds: float,
    pairs: list[tuple[str, str]] | None = None,
) -> tuple[Run, list[tuple[str, str]]]:  # fmt: skip
    robot = robot_file(tmp_path, "centauro")
    stack = stack_file(
        tmp_path, "centauro.yaml", robot, CENTAURO_COLLISION if collision else None,
        f"centauro_{collision}.yaml", CENTAURO_JOINT_SPEED,
    )  # fmt: skip
    session = Session.build(stack, rate=RATE, backend="mujoco")
    try:
        sim, ctl = session.backend, session.loop.controller
        pairs = constrained_pairs(session) if collision else pairs
        assert pairs
        meter = Meter(sim.model, sim.data, pairs)  # type: ignore[attr-defined]
        model = session.robot
        model.update(session.loop.q)
        level0 = {f: model.frame_pose(f).translation.copy() for f in WHEELS}
        wheels = {w: sim.body_pose(w).translation.copy() for w in ("wheel_1", "wheel_2")}  # type: ignore[attr-defined]
        for task, xyz in goals.items():
            hand = ctl.get_task(task)
            hand.set_velocity_limits(HAND_SPEED, 1.0)
            hand.set_pose_reference(pin.SE3(hand.get_current_pose().rotation, np.array(xyz)))
        level0_drift = wheel_drift = 0.0
        capsules = np.inf
        for _ in range(int(seconds * RATE)):
            session.step()
            meter()
            model.update(session.loop.q)
            for frame, start in level0.items():
                level0_drift = max(
                    level0_drift, float(np.linalg.norm(model.frame_pose(frame).translation - start))
                )
            for wheel, start in wheels.items():
                moved = sim.body_pose(wheel).translation - start  # type: ignore[attr-defined]
                wheel_drift = max(wheel_drift, float(np.linalg.norm(moved)))
            if collision:
                active = ctl.inequalities[0].active_pairs()
                capsules = min([capsules, *(d for _, _, d in active)])
        assert session.loop.stats.statuses.get("ok", 0) == int(seconds * RATE)
    finally:
        session.close()
    run = Run(
        meter.nearest, meter.nearest_pair, meter.contacts, level0_drift, wheel_drift, capsules
    )
    print(f"CENTAURO {goals} collision={collision}: {run}")
    return run, pairs


@pytest.mark.slow
@pytest.mark.parametrize(
    "motion",
    ["through the front legs", "through each other"],
)
def test_centauro_hands_commanded_into_collision_keep_the_safety_distance_in_mujoco(
    tmp_path: Path, motion: str
) -> None:
    seconds = 2.0
    kept, pairs = centauro_run(tmp_path, MOTIONS[motion], True, seconds)
    free, _ = centauro_run(tmp_path, MOTIONS[motion], False, seconds, pairs)
    assert free.nearest <= 0.0 and free.contacts, free  # without the constraint: contact
    # the level above the hands (the four wheels, 6-D in the world) is not disturbed, with
    # the constraint or without (the IK's frames; in MuJoCo the robot rolls a little)
    assert kept.level0_drift <= 2e-3 and free.level0_drift <= 2e-3
    assert D_S - 1e-4 <= kept.capsules < D_S + 1e-3  # the IK's capsules: held at d_s
    assert not kept.contacts, kept.contacts
    assert kept.nearest >= D_S - TOLERANCE, kept  # MuJoCo's meshes, the measured state


@pytest.mark.slow
def test_centauro_level_zero_without_arm_motion(tmp_path: Path) -> None:
    """The reference for "not disturbed": the same run with the hands held still."""
    still, _ = centauro_run(tmp_path, {}, True, 0.5)
    assert still.level0_drift <= 2e-3 and not still.contacts


# --------------------------------------------------------------------------- G1

G1_ARM = [r".*_(elbow|wrist_(roll|pitch|yaw))_link", ".*_rubber_hand"]
G1_COLLISION = {
    "distance_threshold": D_S,
    "detection_threshold": 0.1,
    "max_pairs": 40,
    "whitelist": G1_ARM,  # every default pair with a forearm or hand link
}
# The shipped stack's velocity bounds (18.5 rad/s on the arms). Without the solver's damping a
# hand held at d_s drives the arm joints between these bounds every tick, and the first-order
# rows let the capsules come to 0.1 mm (tests/test_collision.py).
G1_JOINT_SPEED = 0.5
G1_BODY = ("torso_link", "logo_link", "pelvis", "pelvis_contour_link", "waist_yaw_link")


def g1_into_the_torso(
    tmp_path: Path, collision: bool, pairs: list[tuple[str, str]] | None = None
) -> tuple[Run, list[tuple[str, str]]]:
    """G1's hands sent, in the torso's frame, to the middle of the torso (2 s)."""
    robot = robot_file(tmp_path, "g1")
    stack = stack_file(
        tmp_path, "g1.yaml", robot, G1_COLLISION if collision else None, f"g1_{collision}.yaml",
        G1_JOINT_SPEED,
    )  # fmt: skip
    session = Session.build(stack, rate=RATE, backend="mujoco")
    try:
        sim, ctl = session.backend, session.loop.controller
        if collision:
            pairs = [(a, b) for a, b in constrained_pairs(session) if {a, b} & set(G1_BODY)]
        assert pairs
        meter = Meter(sim.model, sim.data, pairs)  # type: ignore[attr-defined]
        model = session.robot
        model.update(session.loop.q)
        feet = ("left_ankle_roll_link", "right_ankle_roll_link")  # level 0
        start = {f: model.frame_pose(f).translation.copy() for f in feet}
        for task, side in (("LeftHand", 1.0), ("RightHand", -1.0)):
            hand = ctl.get_task(task)
            hand.set_base_link("torso_link")  # as behaviors/handover.py holds the box
            hand.set_velocity_limits(HAND_SPEED, 1.0)
            middle = np.array([0.0, 0.05 * side, 0.15])  # the torso capsule's middle
            hand.set_pose_reference(pin.SE3(hand.get_current_pose().rotation, middle))
        drift, capsules = 0.0, np.inf
        for _ in range(int(2.0 * RATE)):
            session.step()
            meter()
            model.update(session.loop.q)
            for frame, p in start.items():
                drift = max(drift, float(np.linalg.norm(model.frame_pose(frame).translation - p)))
            if collision:
                active = ctl.inequalities[0].active_pairs()
                capsules = min([capsules, *(d for _, _, d in active)])
    finally:
        session.close()
    run = Run(meter.nearest, meter.nearest_pair, meter.contacts, drift, 0.0, capsules)
    print(f"G1 collision={collision}: {run}")
    return run, pairs


@pytest.mark.slow
def test_g1_hands_commanded_into_the_torso_make_no_contact_in_mujoco(tmp_path: Path) -> None:
    kept, pairs = g1_into_the_torso(tmp_path, collision=True)
    free, _ = g1_into_the_torso(tmp_path, collision=False, pairs=pairs)
    assert free.contacts and free.nearest <= 0.0  # without the constraint: into the torso
    assert kept.level0_drift <= 2e-3  # the feet (level 0) stay where they are
    assert kept.capsules >= D_S - TOLERANCE, kept  # the IK's own capsules
    assert not kept.contacts, kept.contacts
    assert kept.nearest >= D_S - TOLERANCE, kept


# --------------------------------------------------------------------------- behaviours


def behaviour_stack(tmp_path: Path, stack: str, robot: str, collision: dict[str, Any]) -> str:
    """A shipped behaviour stack, on its shipped robot file, with the constraint added."""
    data = yaml.safe_load((ROOT / "stacks" / stack).read_text())
    data["robot"] = str(ROOT / "robots" / robot)
    data["constraints"] = [*data.get("constraints", []), "Collision"]
    data["Collision"] = {"type": "CollisionConstraint", **collision}
    path = tmp_path / stack
    path.write_text(yaml.safe_dump(data))
    return str(path)


# The arms against the body and each other. Not against the legs: the box is grasped beside
# the front knees, and the pick as designed passes the forearms through them (MuJoCo, which
# the shipped robot file keeps from self-colliding, measures arm1_5's hull 12 cm into
# knee_1's); with those pairs the constraint stops the hands short of the box at reach_box.
PICK_COLLISION = {
    "distance_threshold": 0.01,
    "whitelist": ["arm[12]_[1-6]", "ball[12]"],
    "blacklist": [["arm[12]_[1-6]|ball[12]", "(hip1|hip2|knee|ankle1|ankle2|wheel)_[1-4]"]],
}
# The hands against the torso, head and pelvis and against each other, and the whole robot
# against the table (the stack's fixed scene object). Not the default pairs: those hold a
# forearm link against its own wrist (elbow-wrist_yaw) or the shoulder against the torso at
# d_s during the lift, and the arms then shake (hand speed at the base-link switch doubles).
HANDOVER_COLLISION = {
    "distance_threshold": 0.01,
    "pairs": [
        [".*_rubber_hand", "torso_link|logo_link|head_link|pelvis_contour_link"],
        [
            "left_rubber_hand|left_wrist_(roll|pitch|yaw)_link",
            "right_rubber_hand|right_wrist_(roll|pitch|yaw)_link",
        ],
    ],
}


@pytest.mark.slow
def test_pick_box_with_the_constraint_keeps_its_outcome(tmp_path: Path) -> None:
    from cartesio_cli.behave import load_behaviour, run_behaviour
    from cartesio_cli.behave.launch import open_session

    path = ROOT / "behaviors" / "pick_box.py"
    base = load_behaviour(path)
    stacks = {
        "stack": behaviour_stack(tmp_path, "centauro_box.yaml", "centauro.yaml", PICK_COLLISION),
        "wheeled_stack": behaviour_stack(
            tmp_path, "centauro_wheeled.yaml", "centauro.yaml", PICK_COLLISION
        ),
    }
    cls = type("PickBoxAvoiding", (base,), stacks)
    session, robot = open_session(cls, path, "mujoco")
    assert session.loop.controller.inequalities  # type: ignore[attr-defined]
    sim = robot.simulation
    base0 = sim.base_pose()
    result = run_behaviour(cls(), robot)
    session.close()
    metrics = result.metrics
    print(metrics, f"{result.duration:.1f} s simulated in {result.wall:.1f} s")
    check_pick_box(result, robot, base0)  # tests/test_pick_box.py's outcome, unchanged
    assert robot.loop.controller.inequalities  # type: ignore[attr-defined]


@pytest.mark.slow
def test_handover_with_the_constraint_keeps_its_outcome(tmp_path: Path) -> None:
    from cartesio_cli.behave import load_behaviour, run_behaviour
    from cartesio_cli.behave.launch import open_session

    path = ROOT / "behaviors" / "handover.py"
    base = load_behaviour(path)
    stack = behaviour_stack(tmp_path, "g1_handover.yaml", "g1.yaml", HANDOVER_COLLISION)
    cls = type("HandoverAvoiding", (base,), {"stack": stack})
    session, robot = open_session(cls, path, "mujoco")
    constraint = session.loop.controller.inequalities[0]  # type: ignore[attr-defined]
    assert [o.name for o in constraint.obstacles] == ["table"]
    result = run_behaviour(cls(), robot)
    session.close()
    metrics = result.metrics
    print(metrics, f"{result.duration:.1f} s simulated in {result.wall:.1f} s")
    check_handover(result)  # tests/test_handover.py's outcome, unchanged
