"""CENTAURO picks a box from the ground, turns 90° on its wheels carrying it, puts it down.

The paper's Section IV-B, as a behaviour::

    cartesio behave behaviors/pick_box.py            # MuJoCo, headless
    cartesio behave behaviors/pick_box.py --video pick_box.mp4

1. ``clear_knees``: new postural reference for the front knees (away from the arms): the
   front wheels roll without slipping while the legs open;
2. ``reach_box``: both hands beside the box, then down to grasp height;
3. ``squeeze_box``: the hands pushed into the box's side faces — the arm servos press, and
   friction holds the box (nothing attaches it);
4. ``lift_box``: both hands up; the box must come off the ground with them;
5. ``load_wheeled``: swap to the ``wheeled`` controller (stacks/centauro_wheeled.yaml);
6. ``turn_waist``: a 90° waist yaw, which that controller realises by steering and rolling the
   wheels; the box must stay off the ground;
7. ``release``: the box lowered to the ground, the arms opened and raised.

In-process on MuJoCo every physical claim is measured (``checks``: box height, pelvis yaw,
wheel slip, box at rest, robot upright) and a failed check fails the behaviour.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from cartesio_cli.behave import (
    Behaviour,
    Robot,
    State,
    hold,
    load_controller,
    reach_pose,
    reach_poses,
    set_posture,
)
from cartesio_cli.behave.checks import (
    AtEnd,
    AtStart,
    Change,
    Lowest,
    Metered,
    ground_truth,
    smallest_change,
)
from cartesio_cli.behave.measure import WheelSlipMeter, tilt, touching, yaw
from cartesio_cli.behave.objects import (
    Box,
    BoxMeasures,
    Hand,
    beside_faces,
    forearm_pointing,
    within_reach,
)
from cartesio_cli.behave.steps import move_by, released, yawed

HERE = Path(__file__).resolve().parent
BALL_RADIUS = 0.07  # the hands are balls (collision mesh ~0.07 m radius)
HANDS = (
    Hand("LeftArm", "arm1_8", 1.0, collision=("ball1",), elbow="arm1_5", radius=BALL_RADIUS),
    Hand("RightArm", "arm2_8", -1.0, collision=("ball2",), elbow="arm2_5", radius=BALL_RADIUS),
)
WHEELS = ("wheel_1", "wheel_2", "wheel_3", "wheel_4")
WHEEL_JOINTS = ("j_wheel_1", "j_wheel_2", "j_wheel_3", "j_wheel_4")
WHEEL_RADIUS = 0.124
UP = np.array([0.0, 0.0, 1.0])
OUT = np.array([0.0, 1.0, 0.0])  # away from the box, for the left hand (times `side`)


class PickBox(BoxMeasures, Behaviour):
    """CENTAURO: pick a box from the ground, turn 90° on the wheels, put it down."""

    stack = "../stacks/centauro_box.yaml"
    rate = 500.0  # the references are smooth and slow: 500 Hz halves the IK cost
    budget = 90.0

    box = "box"
    hands = HANDS
    rest = "ground"  # the quantity holding where the box stood
    wheeled_stack = str(HERE.parent / "stacks" / "centauro_wheeled.yaml")
    # Front knees opened by ~0.35 rad. (Bent further instead, they leave the rear hips so
    # little range in the crouch that the wheeled turn drives hip_pitch_3 into its limit.)
    knees = {"knee_pitch_1": -1.2, "knee_pitch_2": 1.2}
    knee_time = 3.0  # s for the knee change (the front wheels roll meanwhile)
    front_wheel_holds = ("Wheel1", "Wheel2")  # 6-D holds released while the knees move
    min_knee_change = 0.2  # rad each front knee must move (acceptance)
    reach = 0.95  # m, farthest box centre from the pelvis (horizontal) the arms can grasp
    clearance = 0.05  # m between the balls and the box faces while approaching
    forearm = (-0.5, 0.3, 1.0)  # forearm direction (x back, y outwards, z up) at the grasp
    grasp_below_top = 0.07  # m, height of the hand centres below the box top
    squeeze = 0.02  # m the hands are commanded inside each face
    squeeze_force = 20.0  # N each hand must press at least (acceptance)
    lift = 0.28  # m commanded lift of the hands (the arms sag a little under the box)
    turn = 90.0  # deg of waist yaw
    turn_time = 10.0  # s
    min_lift = 0.15  # m the box bottom must rise (acceptance)
    max_side_slip = 0.01  # m a wheel may slip on the floor in the knee change and the turn

    clear_knees = State(initial=True)
    reach_box = State()
    squeeze_box = State()
    lift_box = State()
    load_wheeled = State()
    turn_waist = State()
    release = State()
    done = State(final=True)
    failed = State(final=True)

    succeeded = (
        clear_knees.to(reach_box)
        | reach_box.to(squeeze_box)
        | squeeze_box.to(lift_box)
        | lift_box.to(load_wheeled)
        | load_wheeled.to(turn_waist)
        | turn_waist.to(release)
        | release.to(done)
    )
    aborted = failed.from_.any()

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.grasp_rotation: dict[str, np.ndarray] = {}  # per hand task, set in reach_box

    def beside_box(self, robot: Robot, inward: float, z: float) -> dict[str, Any]:
        """Both hands at height ``z`` beside the box (as it is now), ``inward`` m inside its
        side faces (negative: outside)."""
        box = Box.of(robot, self.box)
        return beside_faces(box, HANDS, self.grasp_rotation, inward, z=z)

    # ------------------------------------------------------------------ the steps
    def do_clear_knees(self, robot: Robot) -> None:
        # the front wheels roll as the legs open: their holds are released meanwhile
        with released(robot, self.front_wheel_holds):
            set_posture(robot, "Postural", self.knees, settle=self.knee_time)

    def do_reach_box(self, robot: Robot) -> None:
        box = within_reach(robot, self.box, "pelvis", self.reach)
        # forearms up and a little outwards, so that only the balls touch the box
        self.grasp_rotation = {h.task: forearm_pointing(robot, h, self.forearm) for h in HANDS}
        grasp_height = box.top - self.grasp_below_top
        above = self.beside_box(robot, -self.clearance, box.top + 0.15)
        reach_poses(robot, above, 3.0, tolerance=0.02, timeout=2.0)
        beside = self.beside_box(robot, -self.clearance, grasp_height)
        reach_poses(robot, beside, 3.0, tolerance=0.02, timeout=2.0)

    def do_squeeze_box(self, robot: Robot) -> None:
        grip = self.beside_box(
            robot, self.squeeze, Box.of(robot, self.box).top - self.grasp_below_top
        )
        reach_poses(robot, grip, 1.5, tolerance=None)

    def do_lift_box(self, robot: Robot) -> None:
        move_by(robot, {h.task: UP * self.lift for h in HANDS}, 3.0, tolerance=0.03, timeout=2.0)
        hold(robot, 1.0)

    def do_load_wheeled(self, robot: Robot) -> None:
        load_controller(robot, "wheeled", self.wheeled_stack, settle=0.5)

    def do_turn_waist(self, robot: Robot) -> None:
        waist = robot.task("Waist")
        goal = yawed(waist.get_pose_reference()[0], self.turn)
        reach_pose(
            robot,
            waist,
            goal,
            self.turn_time,
            tolerance=0.05,
            orientation_tolerance=math.radians(2),
        )
        hold(robot, 1.0)

    def do_release(self, robot: Robot) -> None:
        hands = [h.task for h in HANDS]
        move_by(
            robot, {t: -UP * (self.lift - 0.01) for t in hands}, 3.0, tolerance=0.03, timeout=2.0
        )
        move_by(
            robot, {h.task: OUT * h.side * 0.10 for h in HANDS}, 1.5, tolerance=0.03, timeout=2.0
        )
        move_by(robot, {t: UP * 0.15 for t in hands}, 1.5, tolerance=0.03, timeout=2.0)
        hold(robot, 1.0)

    # ------------------------------------------------------------------ what is measured
    def front_knees(self, robot: Robot) -> np.ndarray:
        joints = ground_truth(robot).joint_positions()
        return np.array([joints[knee] for knee in self.knees])

    def wheels_on_ground(self, robot: Robot) -> int:
        return touching(ground_truth(robot), WHEELS)

    def wheel_slip(self, robot: Robot) -> WheelSlipMeter:
        return WheelSlipMeter(ground_truth(robot), WHEELS, WHEEL_JOINTS, WHEEL_RADIUS)

    def pelvis_yaw(self, robot: Robot) -> float:
        return math.degrees(yaw(ground_truth(robot).base_pose()))

    def pelvis_tilt(self, robot: Robot) -> float:
        return math.degrees(tilt(ground_truth(robot).base_pose()))

    checks = {
        "clear_knees": [
            Change(
                "front knee change (rad)",
                front_knees,
                combine=smallest_change,
                at_least="min_knee_change",
            ),
            Metered(
                "wheel slip in knee change (m)",
                wheel_slip,
                read=WheelSlipMeter.slip,
                at_most="max_side_slip",
                digits=4,
            ),
            Lowest("fewest wheels on the ground in knee change", wheels_on_ground, at_least=4),
        ],
        "reach_box": [AtStart("ground", BoxMeasures.resting_height, report=False)],
        "squeeze_box": [
            BoxMeasures.squeezed(),
        ],
        "lift_box": [
            BoxMeasures.lifted(),
        ],
        "turn_waist": [
            Change(
                "pelvis yaw change (deg)",
                pelvis_yaw,
                period=360.0,
                near="turn",
                tolerance=5.0,
                digits=2,
            ),
            Lowest(
                "lowest box height in turn (m)",
                BoxMeasures.box_height,
                above=0.01,
                why="it touched the ground",
            ),
            Metered(
                "max side slip distance (m)",
                wheel_slip,
                read=WheelSlipMeter.side_slip,
                at_most="max_side_slip",
                digits=4,
            ),
            Metered(
                "max side slip speed (m/s)",
                wheel_slip,
                read=WheelSlipMeter.side_slip_speed,
                digits=4,
            ),
            Metered("wheel turns (rad)", wheel_slip, read=WheelSlipMeter.spins, digits=2),
        ],
        "release": [
            AtEnd("box height after release (m)", BoxMeasures.box_height, at_most=0.02),
            AtEnd("pelvis tilt after release (deg)", pelvis_tilt, at_most=10.0, digits=2),
            AtEnd("wheels on the ground after release", wheels_on_ground, at_least=4),
        ],
    }
