"""The interactive REPL: a Python prompt where each task of the controller is a variable."""

from cartesio_cli.repl.command import repl, run_repl
from cartesio_cli.repl.connection import Link, local_link, open_link, remote_link, runner_link
from cartesio_cli.repl.poses import Pose
from cartesio_cli.repl.tasks import PoseTaskVar, PosturalVar, TaskVar, make_task_var

__all__ = [
    "Link",
    "Pose",
    "PoseTaskVar",
    "PosturalVar",
    "TaskVar",
    "local_link",
    "make_task_var",
    "open_link",
    "remote_link",
    "repl",
    "run_repl",
    "runner_link",
]
