"""Behaviours: state machines that sequence references through the CartesianInterface.

A behaviour file (``behaviors/<name>.py``) defines a :class:`Behaviour` subclass; its
states call the step helpers (:func:`reach_pose`, :func:`wait_reached`, :func:`set_posture`,
:func:`change_base_link`, :func:`load_controller`, :func:`wait_for`, :func:`hold`) on the
:class:`Robot` they are given. ``cartesio behave FILE`` runs it in-process on a backend or,
with ``--connect``, against a running server; :func:`run_behaviour` does it from Python.
"""

from cartesio_cli.behave.machine import Behaviour, State, check_behaviour
from cartesio_cli.behave.robot import ClientRobot, InProcessRobot, Robot
from cartesio_cli.behave.runner import BehaviourResult, Transition, load_behaviour, run_behaviour
from cartesio_cli.behave.steps import (
    BehaviourError,
    BehaviourTimeoutError,
    change_base_link,
    hold,
    load_controller,
    pose_error,
    reach_pose,
    reach_poses,
    rotation_between,
    set_posture,
    wait_for,
    wait_reached,
)

__all__ = [
    "Behaviour",
    "BehaviourError",
    "BehaviourResult",
    "BehaviourTimeoutError",
    "ClientRobot",
    "InProcessRobot",
    "Robot",
    "State",
    "Transition",
    "change_base_link",
    "check_behaviour",
    "hold",
    "load_behaviour",
    "load_controller",
    "pose_error",
    "reach_pose",
    "reach_poses",
    "rotation_between",
    "run_behaviour",
    "set_posture",
    "wait_for",
    "wait_reached",
]
