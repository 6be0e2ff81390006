"""CENTAURO picks a box from the ground, turns 90° on its wheels carrying it, puts it down.

The paper's Section IV-B, as a behaviour::

    cartesio behave behaviors/pick_box.py            # MuJoCo, headless
    cartesio behave behaviors/pick_box.py --video pick_box.mp4

1. ``clear_knees``: new postural reference for the front knees (away from the arms): the
   front wheels roll without slipping while the legs open;
2. ``reach_box``: both hands beside the box, then down to grasp height;
3. ``squeeze``: the hands pushed into the box's side faces — the arm servos press, and
   friction holds the box (nothing attaches it);
4. ``lift``: both hands up; the box must come off the ground with them;
5. ``load_wheeled``: swap to the ``wheeled`` controller (stacks/centauro_wheeled.yaml);
6. ``turn``: a 90° waist yaw, which that controller realises by steering and rolling the
   wheels; the box must stay off the ground;
7. ``release``: the box lowered to the ground, the arms opened and raised.

In-process on MuJoCo every physical claim is measured (box height, pelvis yaw, wheel side
slip, box at rest, robot upright) and a failed check fails the behaviour.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.behave import (
    Behaviour,
    BehaviourError,
    Robot,
    State,
    hold,
    load_controller,
    reach_pose,
    reach_poses,
    rotation_between,
    set_posture,
    wait_for,
)
from cartesio_cli.behave.measure import WheelSlipMeter, contact_force, tilt, yaw

HERE = Path(__file__).resolve().parent
HANDS = (
    ("LeftArm", "arm1_8", "ball1", "arm1_5", 1.0),
    ("RightArm", "arm2_8", "ball2", "arm2_5", -1.0),
)
BALL_RADIUS = 0.07  # the hands are balls (collision mesh ~0.07 m radius)
WHEELS = ("wheel_1", "wheel_2", "wheel_3", "wheel_4")
WHEEL_JOINTS = ("j_wheel_1", "j_wheel_2", "j_wheel_3", "j_wheel_4")
WHEEL_RADIUS = 0.124


class PickBox(Behaviour):
    """CENTAURO: pick a box from the ground, turn 90° on the wheels, put it down."""

    stack = "../stacks/centauro_box.yaml"
    rate = 500.0  # the references are smooth and slow: 500 Hz halves the IK cost
    budget = 90.0

    box = "box"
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
        self._orientation: dict[str, np.ndarray] = {}
        self._ground = 0.0

    # ------------------------------------------------------------------ helpers
    def _box_bottom(self, robot: Robot) -> float:
        return (
            float(robot.object_pose(self.box).translation[2]) - robot.object_size(self.box)[2] / 2
        )

    def _hand_targets(self, robot: Robot, inward: float, z: float) -> dict[str, pin.SE3]:
        """World poses of both hands beside the box: ``inward`` m inside the side faces."""
        pose = robot.object_pose(self.box)
        half_width = robot.object_size(self.box)[1] / 2
        offset = half_width + BALL_RADIUS - inward
        targets = {}
        for task, _, _, _, side in HANDS:
            point = pose.translation + pose.rotation @ np.array([0.0, side * offset, 0.0])
            point[2] = z
            targets[task] = pin.SE3(self._orientation[task], point)
        return targets

    def _shift_hands(self, robot: Robot, offset: dict[str, np.ndarray], duration: float) -> None:
        """Move both hands together, each by an offset (in its task's base link)."""
        targets = {}
        for task, delta in offset.items():
            reference = robot.task(task).get_pose_reference()[0]
            targets[task] = pin.SE3(reference.rotation, reference.translation + delta)
        reach_poses(robot, targets, duration, tolerance=0.03, timeout=2.0)

    def _fold_front_legs(self, robot: Robot) -> None:
        """The front knees to their new posture: the front wheels roll meanwhile and are held
        again afterwards (re-activating a task holds where the robot is)."""
        for wheel in self.front_wheel_holds:
            robot.task(wheel).set_active(False)
        set_posture(robot, "Postural", self.knees, settle=self.knee_time)
        for wheel in self.front_wheel_holds:
            robot.task(wheel).set_active(True)

    # ------------------------------------------------------------------ states
    def do_clear_knees(self, robot: Robot) -> None:
        # The front wheels roll (without slipping) as the front legs open; the pelvis rises
        # a little, so the rear knees move too. Judged on the simulated joints and wheels.
        sim = robot.simulation
        if sim is None:
            self._fold_front_legs(robot)
            return
        before = sim.joint_positions()
        meter = WheelSlipMeter(sim, WHEELS, WHEEL_JOINTS, WHEEL_RADIUS)
        grounded = [True]

        def watch() -> None:
            meter.sample()
            grounded[0] &= sim.contact_bodies() >= set(WHEELS)

        stop = robot.every_tick(watch)
        try:
            self._fold_front_legs(robot)
        finally:
            stop()
        after = sim.joint_positions()
        moved = min(abs(after[knee] - before[knee]) for knee in self.knees)
        slip = max(s.lateral_distance + s.longitudinal_distance for s in meter.stats.values())
        self.metrics["front knee change (rad)"] = round(moved, 3)
        self.metrics["wheel slip in knee change (m)"] = round(slip, 4)
        if moved < self.min_knee_change:
            raise BehaviourError(
                f"the front knees moved only {moved:.2f} rad (needed {self.min_knee_change:g})"
            )
        if not grounded[0] or slip > self.max_side_slip:
            raise BehaviourError(
                f"a wheel {'left the ground' if not grounded[0] else 'slid'} while the knees"
                f" moved (slip {slip * 100:.1f} cm, bound {self.max_side_slip * 100:.0f} cm)"
            )

    def do_reach_box(self, robot: Robot) -> None:
        box = robot.object_pose(self.box).translation
        pelvis = robot.frame_pose("pelvis").translation
        distance = float(np.linalg.norm((box - pelvis)[:2]))
        if distance > self.reach:
            raise BehaviourError(
                f"box '{self.box}' is {distance:.2f} m from the pelvis: out of the arms' "
                f"reach (at most {self.reach:.2f} m)"
            )
        self._ground = self._box_bottom(robot)
        top = float(box[2]) + robot.object_size(self.box)[2] / 2
        # forearms up and a little outwards, so that only the balls touch the box
        for task, hand, _, wrist, side in HANDS:
            current = robot.frame_pose(hand)
            forearm = robot.frame_pose(wrist).translation - current.translation
            wanted = np.array([self.forearm[0], side * self.forearm[1], self.forearm[2]])
            self._orientation[task] = rotation_between(forearm, wanted) @ current.rotation
        above = self._hand_targets(robot, -self.clearance, top + 0.15)
        reach_poses(robot, above, 3.0, tolerance=0.02, timeout=2.0)
        beside = self._hand_targets(robot, -self.clearance, top - self.grasp_below_top)
        reach_poses(robot, beside, 3.0, tolerance=0.02, timeout=2.0)

    def do_squeeze_box(self, robot: Robot) -> None:
        top = self._box_bottom(robot) + robot.object_size(self.box)[2]
        grip = self._hand_targets(robot, self.squeeze, top - self.grasp_below_top)
        reach_poses(robot, grip, 1.5, tolerance=None)
        sim = robot.simulation
        if sim is not None:
            forces = {ball: 0.0 for _, _, ball, _, _ in HANDS}

            def pressing() -> bool:
                for ball in forces:
                    forces[ball] = contact_force(sim, ball, self.box)
                return min(forces.values()) > 20.0

            wait_for(robot, pressing, 1.0, f"both hands to press on '{self.box}' (> 20 N)")
            self.metrics["squeeze force (N)"] = round(min(forces.values()), 1)

    def do_lift_box(self, robot: Robot) -> None:
        up = {task: np.array([0.0, 0.0, self.lift]) for task, *_ in HANDS}
        self._shift_hands(robot, up, 3.0)
        hold(robot, 1.0)
        if robot.simulation is not None:
            lifted = self._box_bottom(robot) - self._ground
            self.metrics["lift (m)"] = round(lifted, 3)
            if lifted < self.min_lift:
                raise BehaviourError(
                    f"the box rose only {lifted * 100:.1f} cm (needed {self.min_lift * 100:.0f}):"
                    " it slipped out of the hands"
                )

    def do_load_wheeled(self, robot: Robot) -> None:
        load_controller(robot, "wheeled", self.wheeled_stack, settle=0.5)

    def do_turn_waist(self, robot: Robot) -> None:
        waist = robot.task("Waist")
        start = waist.get_pose_reference()[0]
        goal = pin.SE3(
            pin.rpy.rpyToMatrix(0.0, 0.0, math.radians(self.turn)) @ start.rotation,
            start.translation,
        )

        def turn() -> None:
            reach_pose(
                robot,
                waist,
                goal,
                self.turn_time,
                tolerance=0.05,
                orientation_tolerance=math.radians(2),
            )

        sim = robot.simulation
        if sim is None:
            turn()
            return
        yaw0 = yaw(sim.base_pose())
        meter = WheelSlipMeter(sim, WHEELS, WHEEL_JOINTS, WHEEL_RADIUS)
        lowest = [math.inf]

        def watch() -> None:
            meter.sample()
            lowest[0] = min(lowest[0], self._box_bottom(robot) - self._ground)

        stop = robot.every_tick(watch)
        try:
            turn()
            hold(robot, 1.0)
        finally:
            stop()
        turned = math.degrees(_wrap(yaw(sim.base_pose()) - yaw0))
        worst = meter.worst()
        self.metrics["pelvis yaw change (deg)"] = round(turned, 2)
        self.metrics["lowest box height in turn (m)"] = round(lowest[0], 3)
        self.metrics["max side slip distance (m)"] = round(worst.lateral_distance, 4)
        self.metrics["max side slip speed (m/s)"] = round(worst.lateral_max, 4)
        self.metrics["wheel turns (rad)"] = [round(s.spin, 2) for s in meter.stats.values()]
        if lowest[0] <= 0.01:
            raise BehaviourError("the box touched the ground during the turn")
        if abs(turned - self.turn) > 5.0:
            raise BehaviourError(f"the pelvis turned {turned:.1f}°, not {self.turn:g}° ± 5°")
        if worst.lateral_distance > self.max_side_slip:
            raise BehaviourError(
                f"a wheel slid sideways {worst.lateral_distance * 100:.1f} cm during the turn"
                f" (bound {self.max_side_slip * 100:.0f} cm)"
            )

    def do_release(self, robot: Robot) -> None:
        down = {task: np.array([0.0, 0.0, -(self.lift - 0.01)]) for task, *_ in HANDS}
        self._shift_hands(robot, down, 3.0)
        opened = {task: np.array([0.0, side * 0.10, 0.0]) for task, _, _, _, side in HANDS}
        self._shift_hands(robot, opened, 1.5)
        raised = {task: np.array([0.0, 0.0, 0.15]) for task, *_ in HANDS}
        self._shift_hands(robot, raised, 1.5)
        hold(robot, 1.0)
        sim = robot.simulation
        if sim is not None:
            height = self._box_bottom(robot) - self._ground
            base_tilt = math.degrees(tilt(sim.base_pose()))
            on_ground = sim.contact_bodies() >= set(WHEELS)
            self.metrics["box height after release (m)"] = round(height, 3)
            self.metrics["pelvis tilt after release (deg)"] = round(base_tilt, 2)
            if height > 0.02:
                raise BehaviourError(f"the box is {height * 100:.1f} cm above the ground")
            if base_tilt > 10.0 or not on_ground:
                raise BehaviourError(
                    f"the robot is not upright on its wheels (tilt {base_tilt:.1f}°)"
                )


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi
