"""Behaviours: state machines that sequence references through the CartesianInterface.

A behaviour file (``behaviors/<name>.py``) defines a :class:`Behaviour` subclass; its
states call the step helpers (:func:`reach_pose`, :func:`wait_reached`, :func:`set_posture`,
:func:`change_base_link`, :func:`load_controller`, :func:`wait_for`, :func:`hold`) on the
:class:`Robot` they are given. ``cartesio behave FILE`` runs it in-process on a backend or,
with ``--connect``, against a running server; :func:`run_behaviour` does it from Python.
"""

# The names load on first use, so that the `cartesio` CLI starts without the runtime.
from typing import TYPE_CHECKING

from cartesio_cli.lazy import lazy_getattr

if TYPE_CHECKING:
    from cartesio_cli.behave.machine import (
        Behaviour,
        State,
        check_behaviour,
    )
    from cartesio_cli.behave.robot import (
        ClientRobot,
        InProcessRobot,
        Robot,
    )
    from cartesio_cli.behave.runner import (
        BehaviourResult,
        Transition,
        load_behaviour,
        run_behaviour,
    )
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

_HOMES = {
    "Behaviour": "cartesio_cli.behave.machine",
    "State": "cartesio_cli.behave.machine",
    "check_behaviour": "cartesio_cli.behave.machine",
    "ClientRobot": "cartesio_cli.behave.robot",
    "InProcessRobot": "cartesio_cli.behave.robot",
    "Robot": "cartesio_cli.behave.robot",
    "BehaviourResult": "cartesio_cli.behave.runner",
    "Transition": "cartesio_cli.behave.runner",
    "load_behaviour": "cartesio_cli.behave.runner",
    "run_behaviour": "cartesio_cli.behave.runner",
    "BehaviourError": "cartesio_cli.behave.steps",
    "BehaviourTimeoutError": "cartesio_cli.behave.steps",
    "change_base_link": "cartesio_cli.behave.steps",
    "hold": "cartesio_cli.behave.steps",
    "load_controller": "cartesio_cli.behave.steps",
    "pose_error": "cartesio_cli.behave.steps",
    "reach_pose": "cartesio_cli.behave.steps",
    "reach_poses": "cartesio_cli.behave.steps",
    "rotation_between": "cartesio_cli.behave.steps",
    "set_posture": "cartesio_cli.behave.steps",
    "wait_for": "cartesio_cli.behave.steps",
    "wait_reached": "cartesio_cli.behave.steps",
}
__all__ = sorted(_HOMES)
__getattr__ = lazy_getattr(__name__, _HOMES)
