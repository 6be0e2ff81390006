"""Feedback modules: run every tick between reading the robot and solving the IK.

A module adjusts references from measurements (e.g. the :class:`Stabilizer` shifts the CoM
reference from the feet's force/torque sensors). Modules are listed under ``feedback:`` in a
stack (or robot file) and can be switched on and off at run time
(``Command("set_module", None, {"name": ..., "enabled": ...})``).
"""

from cartesio_cli.feedback.base import FeedbackModule, build_modules
from cartesio_cli.feedback.stabilizer import Stabilizer, center_of_pressure

__all__ = ["FeedbackModule", "Stabilizer", "build_modules", "center_of_pressure"]
