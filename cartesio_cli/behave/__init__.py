"""Behaviours: state machines that sequence references through the CartesianInterface.

A behaviour file (``behaviors/<name>.py``) defines a :class:`Behaviour` subclass; its
states call the step helpers (:func:`reach_pose`, :func:`wait_reached`, :func:`set_posture`,
:func:`change_base_link`, :func:`load_controller`, :func:`wait_for`, :func:`hold`) on the
:class:`Robot` they are given. ``cartesio behave FILE`` runs it in-process on a backend or,
with ``--connect``, against a running server; :func:`run_behaviour` does it from Python.
"""

# The names load on first use, so that the `cartesio` CLI starts without the runtime.
from typing import TYPE_CHECKING

from cartesio_cli.lazy import lazy_exports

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

__all__, __getattr__ = lazy_exports(
    __name__,
    {
        "cartesio_cli.behave.machine": ("Behaviour", "State", "check_behaviour"),
        "cartesio_cli.behave.robot": ("ClientRobot", "InProcessRobot", "Robot"),
        "cartesio_cli.behave.runner": (
            "BehaviourResult",
            "Transition",
            "load_behaviour",
            "run_behaviour",
        ),
        "cartesio_cli.behave.steps": (
            "BehaviourError",
            "BehaviourTimeoutError",
            "change_base_link",
            "hold",
            "load_controller",
            "pose_error",
            "reach_pose",
            "reach_poses",
            "rotation_between",
            "set_posture",
            "wait_for",
            "wait_reached",
        ),
    },
)
