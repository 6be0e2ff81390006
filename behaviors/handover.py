"""G1 picks a box from a low table, lifts it to the chest and turns it to the side.

The CartesI/O paper's first experiment (there on COMAN+), as a behaviour::

    cartesio behave behaviors/handover.py                 # MuJoCo, headless, recorded
    cartesio behave behaviors/handover.py --record /tmp/handover && cartesio plot /tmp/handover

1. ``reach_box``: both hands (references in ``world``) above the box sides, then down beside
   its side faces;
2. ``squeeze_box``: the hands commanded inside the side faces — the arm servos press, and
   friction holds the box (nothing attaches it);
3. ``lift_box``: both hands up to chest level; the box must come off the table with them;
4. ``switch_base``: both hand tasks re-expressed in ``torso_link`` (the robot must not move:
   the hand speed right after the switch is compared with the ticks before);
5. ``turn_torso``: the torso yawed about z (the waist yaw joint; the pelvis orientation is
   held), the hands following in the torso frame, passing the box to the side.

The stack (stacks/g1_handover.yaml) runs the admittance stabilizer throughout. In-process on
MuJoCo every physical claim is measured (box height, hand-box slip, torso yaw, robot upright)
and a failed check fails the behaviour with the number.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.behave import (
    Behaviour,
    BehaviourError,
    Robot,
    State,
    change_base_link,
    hold,
    reach_pose,
    reach_poses,
    wait_for,
)
from cartesio_cli.behave.measure import contact_force, tilt, yaw

# task, distal link (the hand), side (+1 left, -1 right)
HANDS = (("LeftHand", "left_rubber_hand", 1.0), ("RightHand", "right_rubber_hand", -1.0))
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


class Handover(Behaviour):
    """G1: pick a 3 kg box with both hands, lift it, switch base link, turn it to the side."""

    stack = "../stacks/g1_handover.yaml"
    rate = 500.0  # the references are smooth and slow: 500 Hz halves the IK cost
    budget = 60.0

    box = "box"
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

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self._table = 0.0  # box bottom at rest (the table top)
        self._grip = 0.0  # box centre height below the hands' mean once squeezed

    # ------------------------------------------------------------------ helpers
    def _box_bottom(self, robot: Robot) -> float:
        return (
            float(robot.object_pose(self.box).translation[2]) - robot.object_size(self.box)[2] / 2
        )

    def _hand_rotation(self) -> np.ndarray:
        """Forearm (link x) forward and tilted down, palm normal (link y) along world y."""
        return np.asarray(pin.rpy.rpyToMatrix(0.0, math.radians(self.forearm_pitch), 0.0))

    def _hand_targets(self, robot: Robot, inward: float, dz: float) -> dict[str, pin.SE3]:
        """World poses of both wrists with their blocks ``inward`` m inside the side faces."""
        pose = robot.object_pose(self.box)
        offset = robot.object_size(self.box)[1] / 2 - inward
        rotation = self._hand_rotation()
        targets = {}
        for task, _, side in HANDS:
            palm = pose.translation + pose.rotation @ np.array(
                [self.grasp_forward, side * offset, 0.0]
            )
            palm[2] += dz
            in_hand = PALM * [1.0, side, 1.0]
            targets[task] = pin.SE3(rotation, palm - rotation @ in_hand)
        return targets

    def _lower_com(self, robot: Robot) -> None:
        com = robot.task("Com")
        now = com.get_pose_reference()[0]
        low = pin.SE3(now.rotation, now.translation - [0.0, 0.0, self.crouch])
        reach_pose(robot, com, low, 1.5, tolerance=0.02, timeout=1.0)

    def _hands_mean(self, robot: Robot, measured: bool = False) -> np.ndarray:
        """Mean hand position: the IK model's, or ``measured`` in the simulation."""
        sim = robot.simulation if measured else None
        pose = robot.frame_pose if sim is None else sim.body_pose
        return np.mean([pose(link).translation for _, link, _ in HANDS], axis=0)

    def _box_below_hands(self, robot: Robot) -> float:
        box = float(robot.object_pose(self.box).translation[2])
        return float(self._hands_mean(robot, measured=True)[2]) - box

    def _slip(self, robot: Robot) -> float:
        """How far the box has slid down between the (measured) hands since the squeeze (m)."""
        return self._box_below_hands(robot) - self._grip

    def _check_held(self, robot: Robot, where: str) -> None:
        if robot.simulation is None:
            return
        slip = self._slip(robot)
        if slip > self.max_slip:
            raise BehaviourError(
                f"the box slid {slip * 100:.1f} cm down between the hands {where}: dropped"
            )

    # ------------------------------------------------------------------ states
    def do_reach_box(self, robot: Robot) -> None:
        box = robot.object_pose(self.box).translation
        torso = robot.frame_pose(self.torso).translation
        distance = float(np.linalg.norm((box - torso)[:2]))
        if distance > self.reach:
            raise BehaviourError(
                f"box '{self.box}' is {distance:.2f} m from the torso: out of the arms' "
                f"reach (at most {self.reach:.2f} m)"
            )
        self._table = self._box_bottom(robot)
        if self.crouch > 0:
            self._lower_com(robot)
        above = self._hand_targets(robot, -self.clearance, robot.object_size(self.box)[2] / 2)
        reach_poses(robot, above, 2.5, tolerance=0.02, timeout=1.5)
        beside = self._hand_targets(robot, -self.clearance, self.grasp_height)
        reach_poses(robot, beside, 2.0, tolerance=0.02, timeout=1.5)

    def do_squeeze_box(self, robot: Robot) -> None:
        grip = self._hand_targets(robot, self.squeeze, self.grasp_height)
        reach_poses(robot, grip, 1.0, tolerance=None)
        sim = robot.simulation
        if sim is not None:
            forces = {link: 0.0 for _, link, _ in HANDS}

            def pressing() -> bool:
                for link in forces:
                    forces[link] = _hand_force(sim, link, self.box)
                return min(forces.values()) > self.squeeze_force

            wait_for(
                robot,
                pressing,
                1.0,
                f"both hands to press on '{self.box}' (> {self.squeeze_force:g} N)",
            )
            hold(robot, 0.3)
            self.metrics["squeeze force (N)"] = round(min(forces.values()), 1)
        self._grip = self._box_below_hands(robot)

    def do_lift_box(self, robot: Robot) -> None:
        up = self.chest - float(self._hands_mean(robot)[2])
        targets = {}
        for task, _, _ in HANDS:
            reference = robot.task(task).get_pose_reference()[0]
            targets[task] = pin.SE3(reference.rotation, reference.translation + [0.0, 0.0, up])
        reach_poses(robot, targets, 3.0, tolerance=0.04, timeout=1.5)
        hold(robot, 0.5)
        if robot.simulation is not None:
            lifted = self._box_bottom(robot) - self._table
            self.metrics["lift (m)"] = round(lifted, 3)
            if lifted < self.min_lift:
                raise BehaviourError(
                    f"the box rose only {lifted * 100:.1f} cm (needed {self.min_lift * 100:.0f}):"
                    " it slipped out of the hands"
                )
            self._check_held(robot, "while lifting")

    def do_switch_base(self, robot: Robot) -> None:
        # A jump is the hands moving in the frame their tasks hold them in: the world before
        # the switch, the torso after (the torso itself sways with the stabilizer's CoM).
        speeds: list[float] = []
        frame = ["world"]
        tick = 1.0 / self.rate

        def in_frame() -> np.ndarray:
            base = pin.SE3.Identity() if frame[0] == "world" else robot.frame_pose(frame[0])
            return np.array(
                [(base.actInv(robot.frame_pose(link))).translation for _, link, _ in HANDS]
            )

        last = [in_frame()]

        def watch() -> None:
            now = in_frame()
            speeds.append(float(np.max(np.linalg.norm(now - last[0], axis=1))) / tick)
            last[0] = now

        stop = robot.every_tick(watch)
        try:
            hold(robot, 0.2)
            before = len(speeds)
            for task, _, _ in HANDS:
                change_base_link(robot, task, self.torso)
            frame[0] = self.torso
            last[0] = in_frame()
            hold(robot, 0.2)
        finally:
            stop()
        peak_before = max(speeds[:before], default=0.0)
        peak_after = max(speeds[before:], default=0.0)
        self.metrics["hand speed before switch (mm/s)"] = round(peak_before * 1e3, 2)
        self.metrics["hand speed after switch (mm/s)"] = round(peak_after * 1e3, 2)
        if peak_after > 2.0 * peak_before + 0.005:
            raise BehaviourError(
                f"the hands jumped at the base-link switch: {peak_after * 1e3:.1f} mm/s after,"
                f" {peak_before * 1e3:.1f} mm/s before (in their tasks' base frames)"
            )

    def do_turn_torso(self, robot: Robot) -> None:
        torso = robot.task("TorsoOrientation")
        start = torso.get_pose_reference()[0]
        turn = pin.rpy.rpyToMatrix(0.0, 0.0, math.radians(self.turn))
        goal = pin.SE3(turn @ start.rotation, start.translation)
        sim = robot.simulation
        yaw0 = yaw(robot.frame_pose(self.torso))
        worst = [0.0]

        def watch() -> None:
            worst[0] = max(worst[0], self._slip(robot))

        stop = robot.every_tick(watch) if sim is not None else (lambda: None)
        try:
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
        finally:
            stop()
        turned = math.degrees(yaw(robot.frame_pose(self.torso)) - yaw0)
        self.metrics["torso yaw change (deg)"] = round(turned, 1)
        if sim is None:
            return
        turned_sim = math.degrees(yaw(sim.body_pose(self.torso)) - yaw0)
        base_tilt = math.degrees(tilt(sim.base_pose()))
        self.metrics["torso yaw change, measured (deg)"] = round(turned_sim, 1)
        self.metrics["worst box slip in turn (m)"] = round(worst[0], 3)
        self.metrics["box height above table after turn (m)"] = round(
            self._box_bottom(robot) - self._table, 3
        )
        self.metrics["pelvis tilt (deg)"] = round(base_tilt, 2)
        self._check_held(robot, "during the turn")
        if abs(turned_sim - self.turn) > 5.0:
            raise BehaviourError(f"the torso turned {turned_sim:.1f}°, not {self.turn:g}° ± 5°")
        if base_tilt > 10.0:
            raise BehaviourError(f"the robot is not upright (pelvis tilt {base_tilt:.1f}°)")


def _hand_force(sim: Any, hand: str, box: str) -> float:
    """Norm of the contact force between the box and ``hand`` with its forearm (N)."""
    side = hand.split("_", 1)[0]
    return sum(contact_force(sim, f"{side}_{link}", box) for link in ARM_CONTACTS)
