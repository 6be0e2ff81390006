"""The page's side panel: per-task toggles, the marker menu, and postural joint sliders.

User edits become commands through the :class:`Sender`; every refresh the controls are set
back from the latest snapshot, so they show the controller's state whoever changed it.
(A value set from Python reaches our callbacks with ``event.client is None``: ignored.)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from cartesio_cli.client.streaming import posture_sender
from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot
from cartesio_cli.stack.registry import Reference
from cartesio_cli.viz.kinematics import FrameKinematics
from cartesio_cli.viz.markers import CONTINUOUS, WAYPOINTS, TaskMarker
from cartesio_cli.viz.sender import Sender

MODES = ("position", "velocity", "disabled")
# A control changed less than this long ago (s) is not set from the snapshot: the user's
# change may still be on its way to the controller (viser stamps every value change).
USER_GRACE = 1.0


def _from_user(event: Any) -> bool:
    return getattr(event, "client", None) is not None


def _show(handle: Any, value: Any) -> None:
    """Set a control to the controller's value, unless it changed recently."""
    if handle.value != value and time.time() - handle.update_timestamp > USER_GRACE:
        handle.value = value


class TaskPanel:
    """Active / mode / base link toggles and the marker menu of one pose task."""

    def __init__(
        self,
        server: Any,
        task: TaskSnapshot,
        marker: TaskMarker,
        client: Any,
        sender: Sender,
        links: list[str],
        notify: Any,
        expand: bool = True,
    ) -> None:
        self.name = task.name
        self.marker = marker
        self.client = client
        self.sender = sender
        self.notify = notify
        gui = server.gui
        with gui.add_folder(f"{task.name} ({task.kind})", expand_by_default=expand):
            self.active = gui.add_checkbox("active", task.active)
            self.mode = gui.add_dropdown("mode", MODES, initial_value=task.control_mode)
            self.base: Any = None
            if task.reference_kind is Reference.POSE:
                options = [link for link in links if link != task.distal_link]
                if task.base_link not in options:
                    options.insert(0, task.base_link)
                self.base = gui.add_dropdown("base link", options, initial_value=task.base_link)
            self.marker_mode = gui.add_dropdown(
                "marker", (CONTINUOUS, WAYPOINTS), initial_value=CONTINUOUS
            )
            self.segment = gui.add_number("segment time (s)", 1.0, min=0.1, max=60.0, step=0.1)
            self.add = gui.add_button("add waypoint")
            self.send = gui.add_button("send waypoints")
            self.clear = gui.add_button("clear waypoints")
            self.stop = gui.add_button("stop")
        self.active.on_update(self._on_active)
        self.mode.on_update(self._on_mode)
        if self.base is not None:
            self.base.on_update(self._on_base)
        self.marker_mode.on_update(self._on_marker_mode)
        self.add.on_click(self._on_add)
        self.send.on_click(self._on_send)
        self.clear.on_click(lambda _event: self.marker.clear_waypoints())
        self.stop.on_click(self._on_stop)

    def _proxy(self) -> Any:
        return self.client.get_task(self.name)

    def _on_active(self, event: Any) -> None:
        if _from_user(event):
            value = bool(self.active.value)
            self.sender.post(f"{self.name}:active", lambda: self._proxy().set_active(value))

    def _on_mode(self, event: Any) -> None:
        if _from_user(event):
            mode = str(self.mode.value)
            self.sender.post(f"{self.name}:mode", lambda: self._proxy().set_control_mode(mode))

    def _on_base(self, event: Any) -> None:
        if _from_user(event):
            link = str(self.base.value)
            self.sender.post(f"{self.name}:base", lambda: self._proxy().set_base_link(link))

    def _on_marker_mode(self, event: Any) -> None:
        if _from_user(event):
            self.marker.set_mode(str(self.marker_mode.value))

    def _on_add(self, event: Any) -> None:
        if self.marker.mode != WAYPOINTS:
            self.marker_mode.value = WAYPOINTS
            self.marker.set_mode(WAYPOINTS)
        index = self.marker.add_waypoint(float(self.segment.value))
        self.notify(f"{self.name}: waypoint {index} added")

    def _on_send(self, event: Any) -> None:
        count = self.marker.send_waypoints()
        self.notify(f"{self.name}: sent {count} waypoints" if count else "no waypoints to send")

    def _on_stop(self, event: Any) -> None:
        self.sender.post(f"{self.name}:stop", lambda: self._proxy().abort())

    def sync(self, task: TaskSnapshot) -> None:
        """Show the controller's values (unless the user just changed one)."""
        _show(self.active, bool(task.active))
        _show(self.mode, task.control_mode)
        if self.base is not None and task.base_link in self.base.options:
            _show(self.base, task.base_link)


class PosturalPanel:
    """One slider per joint of a postural task, within the joint limits."""

    def __init__(
        self,
        server: Any,
        task: TaskSnapshot,
        client: Any,
        sender: Sender,
        kinematics: FrameKinematics,
        expand: bool = True,
    ) -> None:
        self.name = task.name
        self.client = client
        self.sender = sender
        self.sliders: dict[str, Any] = {}
        robot = kinematics.robot
        posture = task.posture_reference or {}
        expand = expand or len(posture) <= 12
        with server.gui.add_folder(f"{task.name} (joints)", expand_by_default=expand):
            self.active = server.gui.add_checkbox("active", task.active)
            for joint, value in posture.items():
                iv = robot.dof_index(joint)
                lo, hi = float(robot.q_lower[iv]), float(robot.q_upper[iv])
                if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
                    lo, hi = -np.pi, np.pi
                slider = server.gui.add_slider(
                    joint, lo, hi, 0.01, float(np.clip(value, lo, hi)), hint=f"[{lo:.2f}, {hi:.2f}]"
                )
                slider.on_update(self._on_slider(joint, slider))
                self.sliders[joint] = slider
        self.active.on_update(self._on_active)

    def _on_slider(self, joint: str, slider: Any) -> Any:
        def handler(event: Any) -> None:
            if not _from_user(event):
                return
            value = float(slider.value)
            send = posture_sender(self.client.get_task(self.name))
            self.sender.post(f"{self.name}:{joint}", lambda: send({joint: value}))

        return handler

    def _on_active(self, event: Any) -> None:
        if _from_user(event):
            value = bool(self.active.value)
            proxy = self.client.get_task(self.name)
            self.sender.post(f"{self.name}:active", lambda: proxy.set_active(value))

    def sync(self, task: TaskSnapshot) -> None:
        """Show the reference posture (but not over a slider the user is moving)."""
        _show(self.active, bool(task.active))
        for joint, value in (task.posture_reference or {}).items():
            slider = self.sliders.get(joint)
            if slider is not None and abs(float(slider.value) - value) > 5e-4:
                _show(slider, float(np.clip(value, slider.min, slider.max)))


class StatusPanel:
    """Controller, time, solver status and the last message, at the top of the panel."""

    def __init__(self, server: Any) -> None:
        self.text = server.gui.add_markdown("connecting...")
        self.message = ""
        self._shown = ""

    def notify(self, message: str) -> None:
        """Show ``message`` until the next one."""
        self.message = message

    def sync(self, snapshot: Snapshot, safety: Sequence[str] = ()) -> None:
        """Refresh from a snapshot and the safety rules that act (one line each)."""
        text = (
            f"**{snapshot.controller}** controller · t = {snapshot.time:.1f} s · "
            f"solver {snapshot.solver_status}"
        )
        for line in safety:
            text += f"  \n⚠ {line}"
        if self.message:
            text += f"  \n{self.message}"
        if text != self._shown:
            self.text.content = text
            self._shown = text
