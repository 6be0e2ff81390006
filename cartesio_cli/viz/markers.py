"""Interactive markers: a draggable transform control per task with a pose reference.

Like CartesI/O's RViz markers: in *continuous* mode dragging sends pose references as the
marker moves; in *waypoints* mode the marker is parked where it is dropped, *add waypoint*
records it (with a segment time) and *send* plays all of them as one timed trajectory.
When nobody drags it, the marker follows the task's reference, wherever that comes from
(the REPL, a behaviour, a controller swap), so it never jumps when grabbed.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.client.streaming import pose_sender
from cartesio_cli.runtime.snapshot import TaskSnapshot
from cartesio_cli.stack.registry import Reference, reference_of
from cartesio_cli.viz.kinematics import FrameKinematics
from cartesio_cli.viz.sender import Sender

CONTINUOUS = "continuous"
WAYPOINTS = "waypoints"
# After a drag ends, wait this long (s) for the last pose to reach the controller before the
# marker follows the published reference again (else it would flick back for a frame).
SETTLE_AFTER_DRAG = 0.4


def se3_from_viser(position: Any, wxyz: Any) -> pin.SE3:
    """A pose from viser's position and ``(w, x, y, z)`` quaternion."""
    w, x, y, z = (float(v) for v in wxyz)
    quat = pin.Quaternion(w, x, y, z)
    quat.normalize()
    return pin.SE3(quat.matrix(), np.asarray(position, dtype=float))


def viser_from_se3(pose: pin.SE3) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """viser's ``(position, wxyz)`` of a pose."""
    x, y, z, w = pin.Quaternion(pose.rotation).coeffs()
    return tuple(float(v) for v in pose.translation), (float(w), float(x), float(y), float(z))


class TaskMarker:
    """The transform control of one task, and its waypoint list."""

    def __init__(
        self,
        server: Any,
        name: str,
        kind: str,
        client: Any,
        sender: Sender,
        kinematics: FrameKinematics,
        scale: float = 0.2,
    ) -> None:
        self.server = server
        self.name = name
        self.kind = kind
        self.client = client
        self.sender = sender
        self.kinematics = kinematics
        self.reference_kind = reference_of(kind)
        self.position_only = self.reference_kind.position_only
        self.mode = CONTINUOUS
        self.waypoints: list[tuple[float, pin.SE3]] = []
        self._nodes: list[Any] = []
        self._lock = threading.Lock()
        self._dragging = False
        self._released = 0.0
        self._parked = False
        self._base = "world"
        self._reference = pin.SE3.Identity()
        self.handle = server.scene.add_transform_controls(
            f"/tasks/{name}",
            scale=scale,
            disable_rotations=self.position_only,
            depth_test=False,
        )
        server.scene.add_label(f"/tasks/{name}/label", name)
        self.handle.on_update(self._on_update)

    # ------------------------------------------------------------------ poses
    def marker_world(self) -> pin.SE3:
        """Where the marker is, in the world."""
        return se3_from_viser(self.handle.position, self.handle.wxyz)

    def marker_in_base(self) -> pin.SE3:
        """Where the marker is, in the task's base link (orientation kept for 3-D tasks)."""
        pose = self.kinematics.world(self._base).actInv(self.marker_world())
        if self.position_only:
            pose = pin.SE3(self._reference.rotation, pose.translation)
        return pose

    # ------------------------------------------------------------------ dragging
    def _on_update(self, event: Any) -> None:
        if event.client is None:  # our own sync, not a user
            return
        phase = getattr(event, "phase", "update")
        with self._lock:
            if phase == "start":
                self._dragging = True
            elif phase == "end":
                self._dragging = False
                self._released = time.monotonic()
            if self.mode == WAYPOINTS:
                self._parked = True
                return
        self.send_marker_pose()

    def send_marker_pose(self) -> None:
        """Send the marker's pose as the task's reference (through the sender)."""
        pose = self.marker_in_base()
        proxy = self.client.get_task(self.name)
        if self.reference_kind is Reference.POINT:
            position = pose.translation.copy()
            self.sender.post(f"{self.name}:pose", lambda: proxy.set_position_reference(position))
        else:
            send = pose_sender(proxy)
            self.sender.post(f"{self.name}:pose", lambda: send(pose))

    # ------------------------------------------------------------------ waypoints
    def set_mode(self, mode: str) -> None:
        """``continuous`` or ``waypoints``; leaving waypoints drops the unsent ones."""
        self.mode = mode
        if mode == CONTINUOUS:
            self.clear_waypoints()

    def add_waypoint(self, segment_time: float) -> int:
        """Record the marker's pose, ``segment_time`` s after the previous waypoint."""
        start = self.waypoints[-1][0] if self.waypoints else 0.0
        t = start + max(float(segment_time), 0.05)
        self.waypoints.append((t, self.marker_in_base()))
        position, wxyz = viser_from_se3(self.marker_world())
        index = len(self.waypoints)
        path = f"/waypoints/{self.name}/{index}"
        self._nodes.append(
            self.server.scene.add_frame(
                path, axes_length=0.05, axes_radius=0.004, position=position, wxyz=wxyz
            )
        )
        self.server.scene.add_label(f"{path}/label", f"{index}: {t:.1f} s")  # removed with it
        return index

    def send_waypoints(self) -> int:
        """Play the recorded waypoints (times from now); returns how many were sent."""
        waypoints = list(self.waypoints)
        if not waypoints:
            return 0
        proxy = self.client.get_task(self.name)
        self.sender.post(f"{self.name}:waypoints", lambda: proxy.set_waypoints(waypoints))
        self.clear_waypoints()
        return len(waypoints)

    def clear_waypoints(self) -> None:
        """Forget the recorded waypoints; the marker follows the reference again."""
        self.waypoints = []
        for node in self._nodes:
            node.remove()
        self._nodes = []
        self._parked = False

    # ------------------------------------------------------------------ following
    def sync(self, task: TaskSnapshot, force: bool = False) -> None:
        """Follow the task's reference unless a user is dragging (or parked the marker)."""
        if task.reference is None:
            return
        self._base = task.base_link
        self._reference = task.reference
        if not force and self._user_active():
            return
        world = self.kinematics.world(task.base_link) * task.reference
        position, wxyz = viser_from_se3(world)
        if not np.allclose(position, self.handle.position, atol=1e-5) or not np.allclose(
            wxyz, self.handle.wxyz, atol=1e-5
        ):
            self.handle.position = position
            self.handle.wxyz = wxyz

    def _user_active(self) -> bool:
        """Whether a user is dragging, parked the marker, or just let go of it."""
        with self._lock:
            if self._dragging or self._parked:
                return True
            if time.monotonic() - self._released < SETTLE_AFTER_DRAG:
                return True
        # A user's pose arrives (and is stamped) before our callback runs: do not undo it.
        return time.time() - self.handle.update_timestamp < SETTLE_AFTER_DRAG

    def remove(self) -> None:
        """Take the marker out of the scene."""
        self.clear_waypoints()
        self.handle.remove()
