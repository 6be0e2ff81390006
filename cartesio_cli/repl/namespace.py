"""What the REPL's namespace holds: one variable per task plus a few global helpers."""

from __future__ import annotations

import builtins
import keyword
import re
from typing import Any

import numpy as np
import pinocchio as pin
from rich.console import Console as RichConsole
from rich.text import Text

from cartesio_cli.repl.status import safety_table, status_table
from cartesio_cli.repl.tasks import PoseTaskVar, TaskVar, make_task_var

CHEAT_SHEET = (
    ("reading", "T.pose  T.ref  T.xyz  T.velocity  T.state  T.error  T.mode  T.base_link"),
    ("moving", "T.move(dx=, dy=, dz=, droll=, dpitch=, dyaw=, t=2, wait=False, local=False)"),
    ("", "T.goto([x, y, z]) / T.goto(z=0.4, rpy=[r, p, y], t=2)   T.stop()   T.wait()"),
    ("", "T.waypoints((1, [x, y, z]), (2, [x, y, z, r, p, y]))  (incremental=True: offsets)"),
    ("velocity", "T.jog(vx=0.05, wz=0.2, t=1)  (in the background, back to position mode after)"),
    ("", "keys(T)  keyboard teleoperation until 'q'"),
    ("settings", 'T.base_link = "link"   T.mode = "velocity"   T.active = False   T.gain = 0.1'),
    ("posture", "Postural.posture   Postural.set(joint=value)   Postural.move(joint=delta)"),
    ("global", "status()  stop()  reset()  wait()  state()  tasks  client  tb()  help(T.move)"),
    ("safety", 'safety()  obstacle("ball", "sphere", at=[x, y, z], radius=0.05)'),
    ("", 'move_obstacle("ball", [x, y, z])  remove_obstacle("ball")'),
    ("contacts", 'contact("right_sole", False)  (released: a foot to lift)  contact("right_sole")'),
    ("raw", "T.set_pose_reference(SE3(...)), T.get_task_state(), ... (the CartesianInterface)"),
)


def variable_name(task: str, taken: set[str]) -> str:
    """A Python identifier for a task name, not clashing with ``taken``."""
    name = re.sub(r"\W", "_", task)
    if not name or name[0].isdigit() or keyword.iskeyword(name):
        name = f"task_{name}"
    while name in taken:
        name += "_task"
    return name


class Helpers:
    """The global helpers, bound to one client."""

    def __init__(self, client: Any, tasks: dict[str, TaskVar], console: RichConsole) -> None:
        self.client = client
        self.tasks = tasks
        self.console = console

    def status(self) -> None:
        """A table of every task: activity, mode, frames, state, position, error."""
        self.console.print(status_table(self.client.get_state()))

    def state(self) -> Any:
        """The latest snapshot (``state().q``, ``.tasks``, ``.time``, ...)."""
        return self.client.get_state()

    def stop(self) -> None:
        """Stop every moving task (jogs too)."""
        for var in self.tasks.values():
            if isinstance(var, PoseTaskVar):
                var.stop()

    def reset(self) -> None:
        """Every task holds the robot's current state."""
        self.client.reset()

    def wait(self, timeout: float = 30.0) -> bool:
        """Block until every task is ``online`` (True) or ``timeout`` s pass (False)."""
        return bool(
            self.client.wait_until(
                lambda s: all(t.state == "online" for t in s.tasks.values()), timeout
            )
        )

    def contact(self, link: str, active: bool = True) -> None:
        """Make ``link`` a contact again, or release it (``contact("right_sole", False)``:
        a foot about to lift; acceleration controller)."""
        self.client.set_contact(link, active)

    def obstacle(
        self, name: str, type: str = "sphere", at: Any = (0.0, 0.0, 0.0), **size: Any
    ) -> None:
        """Avoid an obstacle from now on: ``obstacle("ball", "sphere", at=[0.5, 0, 0.3],
        radius=0.05)``; also ``"box"`` (``size=[x, y, z]``), ``"capsule"``/``"cylinder"``
        (``radius=, length=``) and ``"plane"``. ``at``: ``[x, y, z]``, ``+ [r, p, y]`` or
        ``+ [qw, qx, qy, qz]``."""
        pose = [float(v) for v in np.asarray(at, dtype=float).ravel()]
        self.client.add_obstacle({"name": name, "type": type, "pose": pose, **_plain(size)})

    def move_obstacle(self, name: str, at: Any) -> None:
        """Move a run-time obstacle (``at`` as in :meth:`obstacle`)."""
        self.client.update_obstacle(name, [float(v) for v in np.asarray(at).ravel()])

    def remove_obstacle(self, name: str) -> None:
        """Stop avoiding a run-time obstacle."""
        self.client.remove_obstacle(name)

    def safety(self) -> None:
        """Which safety rule acts, the run-time obstacles and the closest pairs."""
        self.console.print(safety_table(self.client.get_safety()))

    def commands(self) -> None:
        """The cheat sheet."""
        for heading, line in CHEAT_SHEET:
            text = Text(f"{heading:<10}", style="bold")
            text.append(line)
            self.console.print(text, highlight=False)


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    """Sizes as JSON numbers (NumPy arrays and scalars become lists and floats)."""
    return {
        k: [float(x) for x in np.ravel(v)] if np.ndim(v) else float(v) for k, v in values.items()
    }


def build_namespace(client: Any, extras: dict[str, Any] | None = None) -> dict[str, Any]:
    """Task variables, helpers, ``np``, ``pin`` and ``SE3`` for a client."""
    console = RichConsole()
    namespace: dict[str, Any] = {"__name__": "__cartesio__", "np": np, "pin": pin}
    namespace["SE3"] = pin.SE3
    tasks: dict[str, TaskVar] = {}
    helpers = Helpers(client, tasks, console)
    for name in (
        "status",
        "state",
        "stop",
        "reset",
        "wait",
        "commands",
        "safety",
        "obstacle",
        "move_obstacle",
        "remove_obstacle",
        "contact",
    ):
        namespace[name] = getattr(helpers, name)
    namespace.update(client=client, tasks=tasks, keys=_keys_helper(client, tasks))
    namespace.update(extras or {})
    reserved = set(namespace) | set(dir(builtins)) | {"tb", "exit", "quit", "help"}
    for task in client.get_task_list():
        var = make_task_var(client.get_task(task), client)
        tasks[task] = var
        namespace[variable_name(task, reserved)] = var
        reserved.add(variable_name(task, reserved))
    return namespace


def _keys_helper(client: Any, tasks: dict[str, TaskVar]) -> Any:
    def keys(task: Any = None, speed: float = 0.05) -> None:
        """Keyboard teleoperation of ``task`` (a task variable or name) until 'q'."""
        from cartesio_cli.teleop.app import run_keyboard

        name = task.name if isinstance(task, TaskVar) else task
        run_keyboard(client, task=name, speed=speed)

    return keys


def banner(description: str, namespace: dict[str, Any]) -> str:
    """The text printed when the prompt opens."""
    tasks: dict[str, TaskVar] = namespace["tasks"]
    by_task = {id(v): k for k, v in namespace.items() if isinstance(v, TaskVar)}
    listed = ", ".join(f"{by_task[id(v)]} ({v.kind})" for v in tasks.values())
    example = next((by_task[id(v)] for v in tasks.values() if isinstance(v, PoseTaskVar)), None)
    lines = [f"cartesio REPL: {description}", f"tasks: {listed}"]
    if example is not None:
        lines.append(f"try: {example}.pose   {example}.move(dz=-0.05, t=1)   status()")
    lines.append("commands() lists the helpers; Tab completes; Ctrl-D quits.")
    return "\n".join(lines)
