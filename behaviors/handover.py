"""G1 picks a box from a low table, lifts it to the chest and turns it to the side.

The CartesI/O paper's first experiment (there on COMAN+), as a behaviour::

    cartesio behave behaviors/handover.py                 # MuJoCo, headless, recorded
    cartesio behave behaviors/handover.py --record /tmp/handover && cartesio plot /tmp/handover

1. ``reach_box``: both hands (references in ``world``) above the box sides, then down beside
   its side faces;
2. ``squeeze_box``: the hands commanded inside the side faces — the arm servos press, and
   friction holds the box (nothing attaches it);
3. ``lift_box``: both hands up to chest level; the box must come off the table with them;
4. ``switch_base``: both hand tasks re-expressed in ``torso_link``: the hands must not move
   (their simulated speed in their tasks' frame, after the switch and before);
5. ``turn_torso``: the torso yawed about z (the waist yaw joint; the pelvis orientation is
   held), the hands following in the torso frame, passing the box to the side.

The stack (stacks/g1_handover.yaml) runs the admittance stabilizer throughout. In-process on
MuJoCo every physical claim is measured (``checks``: box height, hand-box slip, hand speed,
torso yaw, robot upright) and a failed check fails the behaviour with the number.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.behave import (
    Behaviour,
    Robot,
    State,
    change_base_link,
    hold,
    reach_pose,
    reach_poses,
)
from cartesio_cli.behave.checks import AtEnd, AtStart, Change, Highest, ground_truth
from cartesio_cli.behave.measure import body_velocity, tilt, yaw
from cartesio_cli.behave.objects import (
    Box,
    BoxMeasures,
    Hand,
    beside_faces,
    hands_mean,
    within_reach,
)
from cartesio_cli.behave.steps import move_by, yawed

# Centre of the palm face in the hand frame, for the left hand (the right one mirrors y): the
# inner face of the palm pad of robots/g1.yaml (`contact_pads`), the hull of the mitten.
PALM = np.array([0.066, -0.048, 0.010])
# The hand and forearm links whose collision geoms may press on the box.
ARM_CONTACTS = (
    "rubber_hand",
    "elbow_link",
    "wrist_roll_link",
    "wrist_pitch_link",
    "wrist_yaw_link",
)


def g1_hand(task: str, side: str, sign: float) -> Hand:
    """A G1 rubber hand: its palm pad touches, and so may its forearm."""
    return Hand(
        task,
        f"{side}_rubber_hand",
        sign,
        collision=tuple(f"{side}_{link}" for link in ARM_CONTACTS),
        palm=tuple(PALM * [1.0, sign, 1.0]),
    )


HANDS = (g1_hand("LeftHand", "left", 1.0), g1_hand("RightHand", "right", -1.0))
UP = np.array([0.0, 0.0, 1.0])


def hand_speed_in(frame: str) -> Callable[[Any, Robot], float | None]:
    """Speed (mm/s) of the faster simulated hand relative to the body ``frame``, while both
    hand tasks hold their hands in that frame (else not measured)."""

    def speed(behaviour: Any, robot: Robot) -> float | None:
        if any(robot.task(h.task).get_base_link() != frame for h in HANDS):
            return None
        sim = ground_truth(robot)
        return 1e3 * max(float(np.linalg.norm(body_velocity(sim, h.link, frame))) for h in HANDS)

    return speed


class Handover(BoxMeasures, Behaviour):
    """G1: pick a 3 kg box with both hands, lift it, switch base link, turn it to the side."""

    stack = "../stacks/g1_handover.yaml"
    rate = 500.0  # the references are smooth and slow: 500 Hz halves the IK cost
    budget = 60.0

    box = "box"
    hands = HANDS
    rest = "table"  # the quantity holding where the box stood
    torso = "torso_link"
    reach = 0.45  # m, farthest box centre from the torso (horizontal) the arms can grasp
    crouch = 0.0  # m the CoM is lowered (knees bent) to reach down to the box
    clearance = 0.04  # m between the hands and the box faces while approaching
    forearm_pitch = 30.0  # deg the forearms point down from horizontal at the grasp
    grasp_height = 0.0  # m of the palms above the box centre
    grasp_forward = 0.02  # m of the palms ahead of the box centre
    squeeze = 0.03  # m the hands are commanded inside each face
    chest = 0.92  # m, world height of the hands once lifted ("chest level")
    turn = 45.0  # deg of torso yaw (positive: to the robot's left)
    turn_time = 4.0  # s
    min_lift = 0.15  # m the box bottom must rise above the table (acceptance)
    max_slip = 0.04  # m the box may slide down between the hands (more: dropped)
    squeeze_force = 15.0  # N each hand must press at least
    max_hand_speed = 20.0  # mm/s of the held hands at the base-link switch (more: a jump)

    reach_box = State(initial=True)
    squeeze_box = State()
    lift_box = State()
    switch_base = State()
    turn_torso = State()
    done = State(final=True)
    failed = State(final=True)

    succeeded = (
        reach_box.to(squeeze_box)
        | squeeze_box.to(lift_box)
        | lift_box.to(switch_base)
        | switch_base.to(turn_torso)
        | turn_torso.to(done)
    )
    aborted = failed.from_.any()

    def beside_box(self, robot: Robot, inward: float, above: float) -> dict[str, pin.SE3]:
        """Both hands beside the box (as it is now), palms ``inward`` m inside its side faces
        (negative: outside) and ``above`` m above its centre; forearms pitched down, palm
        normals (link y) along the world y."""
        rotation = pin.rpy.rpyToMatrix(0.0, math.radians(self.forearm_pitch), 0.0)
        box = Box.of(robot, self.box)
        return beside_faces(box, HANDS, rotation, inward, forward=self.grasp_forward, above=above)

    # ------------------------------------------------------------------ the steps
    def do_reach_box(self, robot: Robot) -> None:
        box = within_reach(robot, self.box, self.torso, self.reach, "torso")
        if self.crouch > 0:  # the CoM lowered: the knees bend
            move_by(robot, {"Com": -UP * self.crouch}, 1.5, tolerance=0.02, timeout=1.0)
        above = self.beside_box(robot, -self.clearance, box.size[2] / 2)
        reach_poses(robot, above, 2.5, tolerance=0.02, timeout=1.5)
        beside = self.beside_box(robot, -self.clearance, self.grasp_height)
        reach_poses(robot, beside, 2.0, tolerance=0.02, timeout=1.5)

    def do_squeeze_box(self, robot: Robot) -> None:
        grip = self.beside_box(robot, self.squeeze, self.grasp_height)
        reach_poses(robot, grip, 1.0, tolerance=None)

    def do_lift_box(self, robot: Robot) -> None:
        up = self.chest - float(hands_mean(robot, HANDS)[2])
        move_by(robot, {h.task: UP * up for h in HANDS}, 3.0, tolerance=0.04, timeout=1.5)
        hold(robot, 0.5)

    def do_switch_base(self, robot: Robot) -> None:
        hold(robot, 0.2)
        for hand in HANDS:
            change_base_link(robot, hand.task, self.torso)
        hold(robot, 0.2)

    def do_turn_torso(self, robot: Robot) -> None:
        torso = robot.task("TorsoOrientation")
        goal = yawed(torso.get_pose_reference()[0], self.turn)
        reach_pose(
            robot,
            torso,
            goal,
            self.turn_time,
            tolerance=None,
            orientation_tolerance=math.radians(3),
            timeout=1.5,
        )
        hold(robot, 1.0)

    # ------------------------------------------------------------------ what is measured
    def box_below_hands(self, robot: Robot) -> float:
        box = float(robot.object_pose(self.box).translation[2])
        return float(hands_mean(robot, HANDS, measured=True)[2]) - box

    def box_slip(self, robot: Robot) -> float:
        """How far the box slid down between the simulated hands since the squeeze (m)."""
        return self.box_below_hands(robot) - self.measured["grip"]

    def torso_yaw(self, robot: Robot) -> float:
        return math.degrees(yaw(robot.frame_pose(self.torso)))  # what the IK believes

    def torso_yaw_measured(self, robot: Robot) -> float:
        return math.degrees(yaw(ground_truth(robot).body_pose(self.torso)))

    def pelvis_tilt(self, robot: Robot) -> float:
        return math.degrees(tilt(ground_truth(robot).base_pose()))

    checks = {
        "reach_box": [AtStart("table", BoxMeasures.resting_height, report=False)],
        "squeeze_box": [
            BoxMeasures.squeezed(),
            AtEnd("grip", box_below_hands, settle=0.3, report=False),  # once the grip settled
        ],
        "lift_box": [
            BoxMeasures.lifted(),
            AtEnd("box slip after lift (m)", box_slip, at_most="max_slip", why="dropped"),
        ],
        "switch_base": [
            Highest("hand speed before switch (mm/s)", hand_speed_in("world"), digits=2),
            Highest(
                "hand speed after switch (mm/s)",
                hand_speed_in("torso_link"),
                at_most="max_hand_speed",
                why="the hands jumped at the base-link switch",
                digits=2,
            ),
        ],
        "turn_torso": [
            Change("torso yaw change (deg)", torso_yaw, digits=1),
            Change(
                "torso yaw change, measured (deg)",
                torso_yaw_measured,
                near="turn",
                tolerance=5.0,
                digits=1,
            ),
            Highest("worst box slip in turn (m)", box_slip, at_most="max_slip", why="dropped"),
            AtEnd("box height above table after turn (m)", BoxMeasures.box_height),
            AtEnd("pelvis tilt (deg)", pelvis_tilt, at_most=10.0, why="not upright", digits=2),
        ],
    }
