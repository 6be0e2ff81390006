"""Teleoperation: jog a task's velocity reference from the keyboard or a gamepad.

``command`` is the ``cartesio teleop`` command, ``app`` the key loop, ``jogger`` the velocity
streaming.
"""
