"""Teleoperation: jog a task's velocity reference from the keyboard or a gamepad."""

from cartesio_cli.teleop.app import Teleop, run_keyboard
from cartesio_cli.teleop.command import teleop
from cartesio_cli.teleop.jogger import Jogger

__all__ = ["Jogger", "Teleop", "run_keyboard", "teleop"]
