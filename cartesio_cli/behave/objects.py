"""Hands and the objects they hold: named records and the geometry of a bimanual grasp.

A behaviour describes each hand once, as a :class:`Hand` (its task, its link, the bodies that
touch things), and reads a box-shaped scene object as a :class:`Box` (its pose and size, as
measured now). :func:`beside_faces` gives the hand poses beside the box's side faces, a
little outside (approach) or inside (squeeze)::

    HANDS = (Hand("LeftArm", "arm1_8", side=1.0, radius=0.07),
             Hand("RightArm", "arm2_8", side=-1.0, radius=0.07))

    box = within_reach(robot, "box", "pelvis", reach=0.95)
    grip = beside_faces(box, HANDS, rotation, inward=0.02, z=box.top - 0.07)
    reach_poses(robot, grip, 1.5, tolerance=None)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.behave.checks import AtEnd, Check, Until
from cartesio_cli.behave.robot import Robot
from cartesio_cli.behave.steps import BehaviourError, rotation_between

__all__ = [
    "Box",
    "BoxMeasures",
    "Hand",
    "beside_faces",
    "box_bottom",
    "forearm_pointing",
    "hands_mean",
    "within_reach",
]


@dataclass(frozen=True)
class Hand:
    """One hand of a bimanual behaviour."""

    task: str
    """The Cartesian task that moves the hand."""
    link: str
    """The task's distal link (the hand)."""
    side: float
    """+1 for the left hand, -1 for the right one: mirrors every lateral offset."""
    collision: tuple[str, ...] = ()
    """Simulated bodies whose contacts with an object are this hand's grip."""
    elbow: str | None = None
    """A link at the elbow: from the hand towards it is the forearm's direction."""
    palm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the hand touches an object, in the hand link's frame (this hand's, mirrored)."""
    radius: float = 0.0
    """From :attr:`palm` to the hand's surface (m): a ball hand's radius, 0 for a flat palm."""


@dataclass(frozen=True)
class Box:
    """A box-shaped scene object as measured now: world pose of its centre, full size."""

    name: str
    pose: pin.SE3
    size: tuple[float, float, float]

    @classmethod
    def of(cls, robot: Robot, name: str) -> Box:
        """The object ``name`` now (measured in a simulation, else as declared)."""
        return cls(name, robot.object_pose(name), robot.object_size(name))

    @property
    def bottom(self) -> float:
        """World height of the bottom face (m)."""
        return float(self.pose.translation[2]) - self.size[2] / 2

    @property
    def top(self) -> float:
        """World height of the top face (m)."""
        return float(self.pose.translation[2]) + self.size[2] / 2

    def beside(
        self,
        hand: Hand,
        inward: float,
        *,
        forward: float = 0.0,
        z: float | None = None,
        above: float = 0.0,
    ) -> np.ndarray:
        """Where ``hand``'s :attr:`~Hand.palm` goes to be ``inward`` m inside the side face
        (the box's ±y face on the hand's side; negative: outside), ``forward`` m along the
        box's x, at world height ``z`` (default: ``above`` m above the box centre)."""
        offset = self.size[1] / 2 + hand.radius - inward
        point = self.pose.translation + self.pose.rotation @ np.array(
            [forward, hand.side * offset, 0.0]
        )
        if z is not None:
            point[2] = z
        else:
            point[2] += above
        return np.asarray(point)


def box_bottom(robot: Robot, name: str) -> float:
    """World height of the bottom face of the box ``name`` now (m)."""
    return Box.of(robot, name).bottom


def beside_faces(
    box: Box,
    hands: Sequence[Hand],
    rotation: np.ndarray | Mapping[str, np.ndarray],
    inward: float,
    **where: Any,
) -> dict[str, pin.SE3]:
    """Pose of every hand's link (by task) with its palm :meth:`Box.beside` the box.

    ``rotation`` is the hands' orientation: one for all, or one per task; ``where`` are
    :meth:`Box.beside`'s ``forward``, ``z``, ``above``.
    """
    targets = {}
    for hand in hands:
        turn = rotation[hand.task] if isinstance(rotation, Mapping) else rotation
        palm = box.beside(hand, inward, **where)
        targets[hand.task] = pin.SE3(turn, palm - turn @ np.array(hand.palm))
    return targets


def within_reach(robot: Robot, name: str, frame: str, reach: float, what: str = "") -> Box:
    """The box ``name``, if its centre is at most ``reach`` m (horizontally) from ``frame``
    (what the IK believes); otherwise the step fails ("out of the arms' reach").
    ``what`` names the frame in the message (default: the frame's name)."""
    box = Box.of(robot, name)
    origin = robot.frame_pose(frame).translation
    distance = float(np.linalg.norm((box.pose.translation - origin)[:2]))
    if distance > reach:
        raise BehaviourError(
            f"box '{name}' is {distance:.2f} m from the {what or frame}: out of the arms' "
            f"reach (at most {reach:.2f} m)"
        )
    return box


def forearm_pointing(robot: Robot, hand: Hand, direction: Sequence[float]) -> np.ndarray:
    """The hand's current orientation, turned so that its forearm (hand → elbow) points along
    ``direction`` (x, y, z in the world; y is mirrored for the right hand)."""
    if hand.elbow is None:
        raise BehaviourError(f"hand '{hand.task}' declares no elbow link", task=hand.task)
    current = robot.frame_pose(hand.link)
    forearm = robot.frame_pose(hand.elbow).translation - current.translation
    wanted = np.array([direction[0], hand.side * direction[1], direction[2]])
    return np.asarray(rotation_between(forearm, wanted) @ current.rotation)


def hands_mean(robot: Robot, hands: Sequence[Hand], measured: bool = False) -> np.ndarray:
    """Mean position of the hands' links: what the IK believes, or ``measured`` (the
    simulated bodies; without a simulation, the IK's)."""
    sim = robot.simulation if measured else None
    pose = robot.frame_pose if sim is None else sim.body_pose
    return np.asarray(np.mean([pose(hand.link).translation for hand in hands], axis=0))


class BoxMeasures:
    """Measures (for ``checks``) of a behaviour whose hands hold the box ``box``.

    The behaviour names the box, its :class:`Hand` records (``hands``) and the quantity under
    which a check keeps the box's resting height (``rest``, e.g. ``AtStart("table",
    BoxMeasures.resting_height)``); :meth:`box_height` is then measured from there.
    """

    box: str
    hands: Sequence[Hand]
    rest: str
    measured: dict[str, Any]

    def resting_height(self, robot: Robot) -> float:
        """Of the box bottom, world (m)."""
        return box_bottom(robot, self.box)

    def box_height(self, robot: Robot) -> float:
        """Of the box bottom above where it rested (m)."""
        return box_bottom(robot, self.box) - self.measured[self.rest]

    def weakest_grip(self, robot: Robot) -> float:
        """Contact force of the hand pressing least on the box (N, simulated)."""
        from cartesio_cli.behave.checks import ground_truth
        from cartesio_cli.behave.measure import grip_force

        sim = ground_truth(robot)
        return min(grip_force(sim, hand.collision, self.box) for hand in self.hands)

    @staticmethod
    def squeezed(bound: str = "squeeze_force") -> Check:
        """The check of a squeeze: each hand presses at least ``bound`` N within 1 s."""
        return Until(
            "squeeze force (N)", BoxMeasures.weakest_grip, above=bound, within=1.0, digits=1
        )

    @staticmethod
    def lifted(bound: str = "min_lift") -> Check:
        """The check of a lift: the box rose at least ``bound`` m with the hands."""
        why = "it slipped out of the hands"
        return AtEnd("lift (m)", BoxMeasures.box_height, at_least=bound, why=why)
