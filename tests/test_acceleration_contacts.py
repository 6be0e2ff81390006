"""The acceleration controller with contacts (issue #18): G1 on its soles' wrenches, in the
kinematic model and standing in MuJoCo on torque motors (``stacks/g1_torque.yaml``)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import G1_FEET, ROOT

from cartesio_cli.controllers.acceleration import AccelerationController
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.source import RobotSource
from cartesio_cli.runtime.commands import Command
from cartesio_cli.session import Session
from cartesio_cli.stack import load_problem, problem_from_dict

STACK = ROOT / "stacks" / "g1_torque.yaml"
GRAVITY = 9.81
MU = 0.8  # the stack's friction_coeff
SOLE_X, SOLE_Y = (-0.05, 0.12), (-0.025, 0.025)  # the stack's CoP limits


def _check_contacts(ci: AccelerationController, tol: float = 1e-6) -> None:
    """Every wrench in its friction pyramid and its CoP in its sole, every torque within its
    effort, the base's rows of ``τ`` zero (the equations of motion hold). ``tol`` is relative
    to the robot's weight (the solvers see the wrenches in units of it)."""
    robot = ci.robot
    contacts = ci.contacts
    assert contacts is not None
    effort = np.asarray(robot.model.effortLimit)
    tol *= sum(inertia.mass for inertia in robot.model.inertias) * GRAVITY
    for frame, wrench in zip(contacts.frames, ci.last_wrenches, strict=True):
        rotation = robot.data.oMf[frame].rotation
        f, tau = rotation.T @ wrench[:3], rotation.T @ wrench[3:]
        fz = f[2]
        assert fz >= -tol
        assert (
            abs(f[0]) <= MU / math.sqrt(2) * fz + tol and abs(f[1]) <= MU / math.sqrt(2) * fz + tol
        )
        assert SOLE_X[0] * fz - tol <= -tau[1] <= SOLE_X[1] * fz + tol
        assert SOLE_Y[0] * fz - tol <= tau[0] <= SOLE_Y[1] * fz + tol
        # the twist about the sole's normal: at most what friction at the corners holds
        centre = np.array([sum(SOLE_X) / 2, sum(SOLE_Y) / 2, 0.0])
        twist = tau[2] - np.cross(centre, f)[2]
        reach = MU / math.sqrt(2) * (SOLE_X[1] - SOLE_X[0] + SOLE_Y[1] - SOLE_Y[0]) / 2 * fz
        assert abs(twist) <= reach + tol
    torque = ci.last_torque
    assert torque is not None
    assert np.all(np.abs(torque[6:]) <= effort[6:] * (1 + 1e-6) + tol)
    assert np.abs(torque[:6]).max() < 1e-4 * max(1.0, float(np.abs(torque).max()))


def _corner_wrench(forces: np.ndarray) -> np.ndarray:
    """The wrench (at the sole's origin, its axes) of one force at each corner of the sole."""
    corners = np.array([[x, y, 0.0] for x in SOLE_X for y in SOLE_Y])
    return np.r_[forces.sum(axis=0), np.cross(corners, forces).sum(axis=0)]


def test_a_sole_twists_only_as_much_as_friction_at_its_corners_holds() -> None:
    """``NormalTorque`` bounds the moment about the sole's normal:
    every wrench that forces at the corners (each in its pyramid) can make passes, the
    largest twist of a centred load is reached, and a sole carrying no weight cannot twist
    (without these rows an unloaded foot was spun about z and G1 fell under an 80 N push)."""
    problem = load_problem(STACK)
    ci = AccelerationController(Session.build(STACK).robot, problem, 1e-3)
    assert ci.contacts is not None
    twist = next(c for c in ci.contacts.twists if c.link == "left_sole")
    mu = MU / math.sqrt(2)
    rotation = pin.rpy.rpyToMatrix(0.1, -0.2, 0.7)  # a tilted sole: world-axes wrenches
    rotate = np.zeros((6, 6))
    rotate[:3, :3] = rotate[3:, 3:] = rotation
    rows = twist.rows(rotation)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        normal = rng.uniform(0.0, 100.0, 4)
        tangent = rng.uniform(-1.0, 1.0, (4, 2))
        tangent[rng.random((4, 2)) < 0.5] = rng.choice([-1.0, 1.0])  # on the pyramid's edges
        local = _corner_wrench(np.c_[tangent * mu * normal[:, None], normal])
        assert np.all(rows @ (rotate @ local) <= 1e-9 * normal.sum())
    half = (SOLE_X[1] - SOLE_X[0] + SOLE_Y[1] - SOLE_Y[0]) / 2
    centre_x = sum(SOLE_X) / 2
    for scale, held in ((0.99, True), (1.01, False)):  # 100 N under the centre, twisted
        local = np.array([0.0, 0.0, 100.0, 0.0, -centre_x * 100.0, scale * mu * half * 100.0])
        assert bool(np.all(rows @ (rotate @ local) <= 0.0)) is held
    assert np.any(rows @ (rotate @ np.array([0, 0, 0, 0, 0, 1.0])) > 0.0)


def test_standing_still_the_soles_carry_the_weight_within_their_cones_and_soles() -> None:
    session = Session.build(STACK)
    loop = session.loop
    ci = loop.controller
    assert isinstance(ci, AccelerationController)
    weight = sum(inertia.mass for inertia in session.robot.model.inertias) * GRAVITY
    for _ in range(300):
        loop.tick()
        _check_contacts(ci)
    assert ci.last_wrenches[:, 2].sum() == pytest.approx(weight, rel=1e-3)
    assert loop.stats.statuses == {"ok": 300}


def test_the_soles_hold_exactly_in_a_level_or_as_constraints() -> None:
    """The soles' zero acceleration holds to the solver's precision whether they are the
    first level or equalities under ``constraints``: the wrenches carrying the weight are not
    pulled towards zero by the solvers' regularisation (they were, by 1.3 mm/s², and the
    constraint form was reported infeasible)."""
    raw = yaml.safe_load(STACK.read_text())
    raw["robot"] = str(ROOT / "robots" / "g1.yaml")
    raw["constraints"] = [*raw["stack"][0], *raw["constraints"]]  # the soles' level
    raw["stack"] = raw["stack"][1:]
    for stack in (load_problem(STACK), problem_from_dict(raw, STACK)):
        session = Session.build(stack)
        loop = session.loop
        ci = loop.controller
        assert isinstance(ci, AccelerationController)
        for _ in range(20):
            loop.tick()
            for name in ("LeftFoot", "RightFoot"):
                task = ci.get_task(name).task
                # 1 µm/s²: a micrometre in a second (it was 1.3 mm/s²)
                assert np.abs(task.J @ ci.last_acceleration - task.b).max() < 1e-6
        assert loop.stats.statuses == {"ok": 20}


def test_moving_the_centre_of_mass_sideways_moves_the_centre_of_pressure_under_it() -> None:
    """3 cm towards the left foot: at rest again the soles' net centre of pressure is under
    the centre of mass (the wrenches balance gravity's moment, not just its weight)."""
    session = Session.build(STACK)
    loop = session.loop
    ci = loop.controller
    assert isinstance(ci, AccelerationController) and ci.contacts is not None
    com = ci.get_task("Com")
    goal = com.get_position_reference() + np.array([0.0, 0.03, 0.0])
    com.set_position_reference(goal)
    for _ in range(2000):
        loop.tick()
        _check_contacts(ci)
    assert np.linalg.norm(session.robot.com() - goal) < 2e-3
    oMf = session.robot.data.oMf
    force, moment = np.zeros(3), np.zeros(3)
    for frame, wrench in zip(ci.contacts.frames, ci.last_wrenches, strict=True):
        force += wrench[:3]
        moment += np.cross(oMf[frame].translation, wrench[:3]) + wrench[3:]
    ground = oMf[ci.contacts.frames[0]].translation[2]
    cop = np.array([-moment[1], moment[0]]) / force[2] + ground * force[:2] / force[2]
    np.testing.assert_allclose(cop, session.robot.com()[:2], atol=2e-3)
    assert loop.stats.statuses == {"ok": 2000}


def test_a_step_of_the_centre_of_mass_is_taken_without_whipping_the_body() -> None:
    """A 2 cm step forward asks the soles for more than their centres of pressure give (the
    reference filter's 10 m/s²): the robot gets there within a millimetre in 2.5 s, no joint
    faster than 2 rad/s (strictly above the posture, the torso was whipped to 8 rad/s and the
    solves failed)."""
    session = Session.build(STACK)
    loop = session.loop
    com = loop.controller.get_task("Com")
    goal = com.get_position_reference() + np.array([0.02, 0.0, 0.0])
    com.set_position_reference(goal)
    fastest = 0.0
    for _ in range(2500):
        loop.tick()
        fastest = max(fastest, float(np.abs(session.robot.v[6:]).max()))
    assert np.linalg.norm(session.robot.com() - goal) < 1e-3
    assert fastest < 2.0
    assert loop.stats.statuses == {"ok": 2500}


def test_a_point_contact_takes_a_force_and_no_moment() -> None:
    """``point_contacts``: the contact's moment is held at zero (a force at the link's
    origin); the other contact keeps its moment; a point not among the contacts is named."""
    raw = yaml.safe_load(STACK.read_text())
    raw["robot"] = str(ROOT / "robots" / "g1.yaml")
    raw["Dynamics"]["point_contacts"] = ["right_sole"]
    raw["constraints"] = [c for c in raw["constraints"] if c not in ("RightCop", "RightTwist")]
    session = Session.build(problem_from_dict(raw, STACK))
    loop = session.loop
    ci = loop.controller
    assert isinstance(ci, AccelerationController)
    for _ in range(50):
        loop.tick()
        np.testing.assert_array_equal(ci.last_wrenches[1, 3:], np.zeros(3))
    assert np.abs(ci.last_wrenches[0, 3:]).max() > 0.1  # the left sole holds the balance
    weight = sum(inertia.mass for inertia in session.robot.model.inertias) * GRAVITY
    assert ci.last_wrenches[:, 2].sum() == pytest.approx(weight, rel=0.05)
    assert loop.stats.statuses == {"ok": 50}
    raw["Dynamics"]["point_contacts"] = ["right_hand"]
    with pytest.raises(CartesioError, match=r"point_contacts \['right_hand'\] are not among"):
        Session.build(problem_from_dict(raw, STACK))


def test_the_contact_types_name_what_they_need() -> None:
    problem = load_problem(STACK)
    with pytest.raises(CartesioError, match="it needs the 'acceleration' controller") as caught:
        IkController(Session.build(STACK).robot, problem, 1e-3)
    assert caught.value.task is not None
    problem.constraints = [c for c in problem.constraints if c.type != "DynamicFeasibility"]
    with pytest.raises(CartesioError, match="needs its contacts|DynamicFeasibility"):
        AccelerationController(Session.build(STACK).robot, problem, 1e-3)


@pytest.mark.slow
def test_g1_stands_10_s_on_torques_and_takes_the_stabilizer_tests_push() -> None:
    """MuJoCo, closed loop, torque motors: 10 s standing (drift < 1 cm, tilt < 1°), every
    tick within the cones, soles and efforts; then the stabilizer test's 80 N, 0.1 s lateral
    push on the pelvis is taken upright, with the measured centre of pressure inside the
    feet (the velocity-level figures next to it: docs/stack-format.md)."""
    problem = load_problem(STACK)
    # a disabled stabilizer: only its measure of the centre of pressure, from the ankles' F/T
    problem.feedback = [{"type": "Stabilizer", "feet": G1_FEET, "enabled": False}]
    session = Session.build(problem, backend="mujoco", feedback=True)
    loop, sim = session.loop, session.backend
    ci = loop.controller
    assert isinstance(ci, AccelerationController)
    pelvis = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    start = sim.base_pose()
    for _ in range(10_000):
        loop.tick()
        _check_contacts(ci)
    pose = sim.base_pose()
    assert np.linalg.norm(pose.translation - start.translation) < 0.01
    assert math.degrees(math.acos(min(1.0, pose.rotation[2, 2]))) < 1.0
    measure = loop.modules[0].measure
    rest = measure(sim.read(), session.robot)[0][1]
    tilt, excursion = 0.0, 0.0
    for k in range(2000):
        sim.data.xfrc_applied[pelvis, :3] = [0.0, 80.0, 0.0] if k < 100 else 0.0
        loop.tick()
        _check_contacts(ci)
        tilt = max(tilt, math.degrees(math.acos(min(1.0, sim.base_pose().rotation[2, 2]))))
        excursion = max(excursion, measure(sim.read(), session.robot)[0][1] - rest)
    print(f"80 N push: peak CoP excursion {excursion * 1e3:.1f} mm, worst tilt {tilt:.2f} deg")
    assert tilt < 2.0 and sim.base_pose().translation[2] > 0.7
    assert 0.02 < excursion < 0.145  # it moved, within the left sole's outer edge
    assert loop.stats.statuses == {"ok": 12_000}


def _shift_over_the_left_sole(session: Session) -> np.ndarray:
    """The centre of mass moved (filtered: 0.05 m/s, 0.2 m/s²) to 90 % of the way over the
    left sole; the reference it started from."""
    com = session.loop.controller.get_task("Com")
    start = com.get_position_reference()
    left = session.robot.frame_pose("left_sole").translation
    com.set_velocity_limits(0.05, 1.0)
    com.set_acceleration_limits(0.2, 1.0)
    com.set_position_reference([start[0], 0.9 * left[1], start[2]])
    return start


def _lift(session: Session, up: float, inwards: float) -> pin.SE3:
    """The right sole released and its foot task stiffened (K_p 100 /s²) towards ``up`` m
    higher and ``inwards`` m towards the left; where it stood."""
    ci = session.loop.controller
    assert isinstance(ci, AccelerationController)
    ci.set_contact("right_sole", False)
    foot = ci.get_task("RightFoot")
    foot.set_lambda(1e-4)
    stood, _ = foot.get_pose_reference()
    foot.set_pose_reference(pin.SE3(stood.rotation, stood.translation + [0, inwards, up]))
    return stood


def test_a_released_contact_takes_no_wrench_and_its_foot_moves() -> None:
    """Kinematic model: the weight over the left sole, the right sole released: its wrench
    is exactly zero and the left carries the robot; the foot lifts 3 cm; put down and made a
    contact again, the weight spreads back over both soles. Bad names are refused."""
    session = Session.build(STACK)
    loop = session.loop
    ci = loop.controller
    assert isinstance(ci, AccelerationController)
    weight = sum(inertia.mass for inertia in session.robot.model.inertias) * GRAVITY
    start = _shift_over_the_left_sole(session)
    for _ in range(4000):
        loop.tick()
    stood = _lift(session, 0.03, 0.0)
    assert ci.get_contacts() == {"left_sole": True, "right_sole": False}
    scratch = session.robot.model.createData()
    for _ in range(2000):
        loop.tick()
        _check_contacts(ci)
        np.testing.assert_array_equal(ci.last_wrenches[1], np.zeros(6))
        # the left sole carries the robot: Newton along z with the tick's c̈ (the swing leg
        # accelerating up weighs on it too)
        robot = session.robot
        pin.centerOfMass(robot.model, scratch, robot.q, robot.v, ci.last_acceleration)
        mass_times_g_plus_a = weight / GRAVITY * (GRAVITY + scratch.acom[0][2])
        assert ci.last_wrenches[0, 2] == pytest.approx(mass_times_g_plus_a, rel=1e-3)
    height = session.robot.frame_pose("right_sole").translation[2] - stood.translation[2]
    assert height == pytest.approx(0.03, abs=1e-3)
    ci.get_task("RightFoot").set_pose_reference(stood)
    for _ in range(2000):
        loop.tick()
    ci.set_contact("right_sole", True)
    ci.get_task("Com").set_position_reference(start)
    for _ in range(3000):
        loop.tick()
        _check_contacts(ci)
    assert ci.last_wrenches[1, 2] == pytest.approx(weight / 2, rel=0.05)
    assert loop.stats.statuses == {"ok": 11_000}
    with pytest.raises(CartesioError, match="'right_foot' is not a contact.*right_sole"):
        ci.set_contact("right_foot", False)
    ik = Session.build(ROOT / "stacks" / "g1.yaml").loop
    future = ik.commands.submit(
        Command("set_contact", None, {"link": "right_sole", "active": False})
    )
    ik.tick()
    with pytest.raises(CartesioError, match="the ik controller has no contacts"):
        future.result(timeout=1.0)


@pytest.mark.slow
def test_g1_lifts_a_foot_on_torques_and_puts_it_down() -> None:
    """MuJoCo, torque motors, closed loop: the weight over the left sole, the right sole
    released, its foot lifted 3 cm (5 cm inwards, under the hip) and put down there, the
    contact made again and the weight spread back: the foot really leaves the floor (MuJoCo
    has no contact on it), the robot stays upright, every tick within the cones, soles and
    efforts."""
    session = Session.build(STACK, backend="mujoco", feedback=True)
    loop, sim = session.loop, session.backend
    ci = loop.controller
    assert isinstance(ci, AccelerationController)
    start_pose = sim.base_pose()
    tilt = 0.0

    def run(ticks: int) -> None:
        nonlocal tilt
        for _ in range(ticks):
            loop.tick()
            _check_contacts(ci)
            tilt = max(tilt, math.degrees(math.acos(min(1.0, sim.base_pose().rotation[2, 2]))))

    start = _shift_over_the_left_sole(session)
    run(4000)
    stood = _lift(session, 0.03, 0.05)
    run(2000)
    lifted = session.robot.frame_pose("right_sole").translation - stood.translation
    assert lifted[2] > 0.025 and abs(lifted[1] - 0.05) < 0.01, lifted
    assert "right_ankle_roll_link" not in sim.contact_bodies()  # in the air
    foot = ci.get_task("RightFoot")
    # down where it is, under the hip (back out, the ankle's roll would reach its limit), to
    # 3 mm above the floor; then a contact again, the foot held only by damping, and down
    placed = pin.SE3(stood.rotation, stood.translation + [0.0, 0.05, 0.0])
    foot.set_pose_reference(pin.SE3(placed.rotation, placed.translation + [0.0, 0.0, 0.003]))
    run(2000)
    ci.set_contact("right_sole", True)
    foot.set_lambda(1e-6)
    foot.set_pose_reference(placed)
    ci.get_task("Com").set_position_reference(start)
    run(3000)
    assert "right_ankle_roll_link" in sim.contact_bodies()
    assert ci.last_wrenches[1, 2] == pytest.approx(ci.last_wrenches[0, 2], rel=0.1)
    assert tilt < 1.0
    drift = sim.base_pose().translation[:2] - start_pose.translation[:2]
    assert np.linalg.norm(drift) < 0.01
    statuses = loop.stats.statuses
    assert set(statuses) <= {"ok", "degraded"} and statuses.get("degraded", 0) <= 10, statuses


PLUGIN_STACK = """
solver_options: {regularization: 1.0e-6, back_end: qpoases}
stack:
  - [left_foot, right_foot]
  - [com]
  - [postural, force_l, force_r]
constraints: [dynamics, fc_l, fc_r, cop_l, cop_r, nt_l, flim_l, flim_r, tlim, jlim, vlim]
left_foot: {lib_name: libcartesio_acceleration_support.so, type: Cartesian,
            distal_link: left_sole, lambda: 1.0e-6, lambda2: 0.01}
right_foot: {lib_name: libcartesio_acceleration_support.so, type: Cartesian,
             distal_link: right_sole, lambda: 1.0e-6, lambda2: 0.01}
com: {lib_name: libcartesio_acceleration_support.so, type: Com, lambda: 0.002}
postural: {lib_name: libcartesio_acceleration_support.so, type: Postural, lambda: 0.001}
force_l: {lib_name: libcartesio_acceleration_support.so, type: Force, link: left_sole,
          weight: 1.0e-6}
force_r: {lib_name: libcartesio_acceleration_support.so, type: Force, link: right_sole,
          weight: 1.0e-6}
dynamics: {lib_name: libcartesio_acceleration_support.so, type: DynamicFeasibility,
           contacts: [left_sole, right_sole], dynamics: true}
fc_l: {lib_name: libcartesio_acceleration_support.so, type: FrictionCone, link: left_sole,
       friction_coeff: 0.8, local: true}
fc_r: {lib_name: libcartesio_acceleration_support.so, type: FrictionCone, link: right_sole,
       friction_coeff: 0.8, local: true}
cop_l: {lib_name: libcartesio_acceleration_support.so, type: CoP, link: left_sole,
        x_limits: [-0.05, 0.12], y_limits: [-0.025, 0.025]}
cop_r: {lib_name: libcartesio_acceleration_support.so, type: CoP, link: right_sole,
        x_limits: [-0.05, 0.12], y_limits: [-0.025, 0.025]}
nt_l: {lib_name: libcartesio_acceleration_support.so, type: NormalTorque, link: left_sole,
       x_limits: [-0.05, 0.12], y_limits: [-0.025, 0.025], friction_coeff: 0.8}
flim_l: {lib_name: libcartesio_acceleration_support.so, type: ForceLimits, link: left_sole,
         min: [-1000, -1000, 0, -100, -100, -100], max: [1000, 1000, 1000, 100, 100, 100],
         local: false}
flim_r: {lib_name: libcartesio_acceleration_support.so, type: ForceLimits, link: right_sole,
         min: [-1000, -1000, 0, -100, -100, -100], max: [1000, 1000, 1000, 100, 100, 100]}
tlim: {lib_name: libcartesio_acceleration_support.so, type: TorqueLimits,
       contacts: [left_sole, right_sole]}
jlim: {lib_name: libcartesio_acceleration_support.so, type: JointLimits}
vlim: {lib_name: libcartesio_acceleration_support.so, type: VelocityLimits}
"""


def test_a_stack_in_the_acceleration_plugins_format_loads_unchanged(tmp_path: Path) -> None:
    """CartesI/O's own keys and ``lib_name``s (the solver options it names are noted and
    left: PIQP solves); standing still, the wrenches carry the weight."""
    path = tmp_path / "plugin.yaml"
    path.write_text(PLUGIN_STACK)
    problem = load_problem(path)
    session = Session.build(problem, robot=RobotSource(ROOT / "robots" / "g1.yaml"),
                            controller="acceleration")  # fmt: skip
    loop = session.loop
    for _ in range(100):
        loop.tick()
        _check_contacts(loop.controller)  # type: ignore[arg-type]
    weight = sum(inertia.mass for inertia in session.robot.model.inertias) * GRAVITY
    assert loop.controller.last_wrenches[:, 2].sum() == pytest.approx(weight, rel=1e-3)  # type: ignore[attr-defined]
    assert loop.stats.statuses == {"ok": 100}
