"""The REPL's task variables: one object per task with short, discoverable helpers.

``LeftArm.pose``, ``LeftArm.move(dz=-0.1, t=2)``, ``LeftArm.goto(z=0.4)``,
``LeftArm.jog(vx=0.05, t=1)``, ``LeftArm.base_link = "torso"``, ``LeftArm.mode``,
``LeftArm.active = False``, ``LeftArm.waypoints((1, [x, y, z]), (2, [x, y, z]))``. Every
raw CartesianInterface method of the task's proxy (``set_pose_reference``, ...) is there too.
Nothing here blocks unless asked (``wait=True``): the prompt stays usable while the robot moves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.interface import task_api
from cartesio_cli.repl.jog import Jog, twist_of
from cartesio_cli.repl.poses import Pose, absolute_pose, as_se3, offset_pose
from cartesio_cli.stack.registry import Reference, reference_of

# The task API's methods, offered as-is on every task variable (when the task kind has them).
PROXY_METHODS = tuple(task_api.all_methods())


class TaskVar:
    """A task of the running controller (every kind): activation, gain, error, state."""

    _helpers: tuple[str, ...] = ("name", "kind", "active", "gain", "error", "state", "wait")

    def __init__(self, proxy: Any, client: Any) -> None:
        object.__setattr__(self, "_proxy", proxy)
        object.__setattr__(self, "_client", client)
        object.__setattr__(self, "name", str(proxy.name))

    # ------------------------------------------------------------------ plumbing
    def __getattr__(self, attr: str) -> Any:
        if attr in PROXY_METHODS:
            return getattr(self._proxy, attr)
        raise AttributeError(
            f"{self.name} ({self.kind}) has no '{attr}'" + _did_you_mean(attr, self._public_names())
        )

    def __setattr__(self, attr: str, value: Any) -> None:
        prop = getattr(type(self), attr, None)
        if isinstance(prop, property) and prop.fset is not None:
            prop.fset(self, value)
            return
        settable = [n for n in self._public_names() if _is_settable(type(self), n)]
        raise AttributeError(
            f"{self.name} has no setting '{attr}' (settings: {', '.join(settable)})"
            + _did_you_mean(attr, settable)
        )

    def __dir__(self) -> list[str]:
        return self._public_names()

    def _public_names(self) -> list[str]:
        names: list[str] = []
        for klass in type(self).__mro__:
            names += list(getattr(klass, "_helpers", ()))
        names += [m for m in PROXY_METHODS if hasattr(self._proxy, m)]
        return sorted(set(names))

    # ------------------------------------------------------------------ every task
    @property
    def kind(self) -> str:
        """Cartesian, Com, Postural, Gaze or Subtask."""
        return str(self._proxy.kind)

    @property
    def active(self) -> bool:
        """Whether the task is part of the problem (assign to change)."""
        return bool(self._proxy.get_active())

    @active.setter
    def active(self, value: bool) -> None:
        self._proxy.set_active(bool(value))

    @property
    def gain(self) -> float:
        """The task's lambda: fraction of the error corrected per tick (assign to change)."""
        return float(self._proxy.get_lambda())

    @gain.setter
    def gain(self, value: float) -> None:
        self._proxy.set_lambda(float(value))

    @property
    def error(self) -> np.ndarray:
        """The task error at the last published tick."""
        return np.asarray(self._proxy.get_task_error())

    @property
    def state(self) -> str:
        """``online`` (holding) or ``reaching`` (moving to a target)."""
        return str(self._proxy.get_task_state())

    def wait(self, timeout: float = 30.0) -> bool:
        """Block until the task is ``online`` (True) or ``timeout`` s pass (False)."""
        return bool(self._proxy.wait_reach(timeout))

    def __repr__(self) -> str:
        flag = "active" if self.active else "inactive"
        return f"<{self.kind} task {self.name}: {flag}, {self.state}>"


class PoseTaskVar(TaskVar):
    """A task with a pose reference (Cartesian, Gaze): moves, jogs, base link, mode."""

    _helpers = (
        "pose",
        "ref",
        "xyz",
        "velocity",
        "base_link",
        "mode",
        "move",
        "goto",
        "jog",
        "stop",
        "waypoints",
    )
    _rotations = True

    def __init__(self, proxy: Any, client: Any) -> None:
        super().__init__(proxy, client)
        object.__setattr__(self, "_jog", None)

    # ------------------------------------------------------------------ reading
    @property
    def pose(self) -> Pose:
        """The current pose, in the base link."""
        return self._pose(self._proxy.get_current_pose())

    @property
    def ref(self) -> Pose:
        """The reference pose (where the task is going), in the base link."""
        return self._pose(self._proxy.get_pose_reference()[0])

    @property
    def xyz(self) -> np.ndarray:
        """The current position (m), in the base link."""
        return np.array(self._proxy.get_current_pose().translation)

    @property
    def velocity(self) -> np.ndarray:
        """The reference twist ``[v, ω]``, in the base link."""
        return np.asarray(self._proxy.get_pose_reference()[1])

    @property
    def base_link(self) -> str:
        """The frame poses are expressed in (assign a link name to change it)."""
        return str(self._proxy.get_base_link())

    @base_link.setter
    def base_link(self, link: str) -> None:
        self._proxy.set_base_link(str(link))

    @property
    def mode(self) -> str:
        """``position``, ``velocity`` or ``disabled`` (assign to change)."""
        return str(self._proxy.get_control_mode())

    @mode.setter
    def mode(self, value: str) -> None:
        self._proxy.set_control_mode(str(value))

    def _pose(self, se3: pin.SE3) -> Pose:
        return Pose(se3, self.base_link, position_only=not self._rotations)

    # ------------------------------------------------------------------ moving
    def move(
        self,
        dx: float = 0.0,
        dy: float = 0.0,
        dz: float = 0.0,
        droll: float = 0.0,
        dpitch: float = 0.0,
        dyaw: float = 0.0,
        t: float | None = None,
        wait: bool = False,
        local: bool = False,
    ) -> Pose:
        """Move relative to the reference: metres and radians, in base-link axes.

        ``t`` seconds for the motion (else as fast as the limits allow); ``wait`` blocks
        until reached; ``local`` takes the offsets in the moving frame's own axes.
        Returns the target.
        """
        self._no_rotation(droll, dpitch, dyaw)
        reference = self._proxy.get_pose_reference()[0]
        target = offset_pose(reference, (dx, dy, dz), (droll, dpitch, dyaw), local)
        return self._send(target, t, wait)

    def goto(
        self,
        pose: Any = None,
        x: float | None = None,
        y: float | None = None,
        z: float | None = None,
        rpy: Sequence[float] | None = None,
        quat: Sequence[float] | None = None,
        t: float | None = None,
        wait: bool = False,
    ) -> Pose:
        """Go to an absolute pose in the base link.

        ``pose`` may be a Pose, an SE3, ``[x, y, z]``, ``[x, y, z, r, p, y]`` or
        ``[x, y, z, qx, qy, qz, qw]``; or give single coordinates (``goto(z=0.4)``), the
        others staying as they are. ``t`` and ``wait`` as in :meth:`move`.
        """
        reference = self._proxy.get_pose_reference()[0]
        if pose is not None:
            reference = as_se3(pose, reference, self.name)
        if not self._rotations and (rpy is not None or quat is not None):
            raise CartesioError(f"a {self.kind} task has no orientation", task=self.name)
        target = absolute_pose(reference, x, y, z, rpy, quat, self.name)
        return self._send(target, t, wait)

    def waypoints(self, *points: Any, incremental: bool = False, wait: bool = False) -> None:
        """Pass through timed poses: ``waypoints((1.0, pose1), (2.5, pose2), ...)``.

        Times are seconds from now; poses as in :meth:`goto`. With ``incremental`` each pose
        is an offset from the current reference (``[dx, dy, dz]`` or a full pose).
        """
        if len(points) == 1 and isinstance(points[0], list):
            points = tuple(points[0])
        reference = self._proxy.get_pose_reference()[0]
        base = pin.SE3.Identity() if incremental else reference
        timed: list[tuple[float, pin.SE3]] = []
        for i, point in enumerate(points):
            try:
                t, pose = point
            except (TypeError, ValueError):
                raise CartesioError(
                    f"waypoint {i} must be (time, pose), got {point!r}", task=self.name
                ) from None
            timed.append((float(t), as_se3(pose, base, self.name)))
        self._proxy.set_waypoints(timed, incremental=incremental)
        if wait and timed:
            self._proxy.wait_reach(timed[-1][0] + 10.0)

    def jog(
        self,
        vx: float = 0.0,
        vy: float = 0.0,
        vz: float = 0.0,
        wx: float = 0.0,
        wy: float = 0.0,
        wz: float = 0.0,
        t: float = 1.0,
    ) -> None:
        """Move at a velocity (m/s, rad/s, base-link axes) for ``t`` s, in the background.

        The task goes to velocity mode for the jog and back afterwards; :meth:`stop` ends it.
        """
        self._no_rotation(wx, wy, wz)
        if not (math.isfinite(t) and t > 0):
            raise CartesioError(f"jog time must be positive, got {t!r}", task=self.name)
        self._cancel_jog()
        twist = twist_of(vx, vy, vz, wx, wy, wz, self.name)
        object.__setattr__(self, "_jog", Jog(self._proxy, twist, t).start())

    def stop(self) -> None:
        """Stop now: cancel a jog, abort a motion (brakes within the limits, then holds)."""
        self._cancel_jog()
        self._proxy.abort()

    # ------------------------------------------------------------------ helpers
    def _send(self, target: pin.SE3, t: float | None, wait: bool) -> Pose:
        if t is None or t <= 0:
            self._proxy.set_pose_reference(target)
            timeout = 30.0
        else:
            self._proxy.set_waypoints([(float(t), target)])
            timeout = float(t) + 10.0
        if wait:
            self._proxy.wait_reach(timeout)
        return self._pose(target)

    def _cancel_jog(self) -> None:
        jog: Jog | None = self._jog
        if jog is not None and jog.running:
            jog.cancel()
            jog.join(3.0)

    def _no_rotation(self, *values: float) -> None:
        if not self._rotations and any(v != 0 for v in values):
            raise CartesioError(f"a {self.kind} task has no orientation", task=self.name)

    def __repr__(self) -> str:
        try:
            pose = repr(self.pose)
        except CartesioError:
            pose = "no pose"
        flag = "" if self.active else ", inactive"
        return f"<{self.kind} {self.name}: {self.mode}, {self.state}{flag}, {pose}>"


class PointVar(PoseTaskVar):
    """A point in the world (the centre of mass...): a position, no orientation."""

    _rotations = False

    def move(  # type: ignore[override]
        self,
        dx: float = 0.0,
        dy: float = 0.0,
        dz: float = 0.0,
        t: float | None = None,
        wait: bool = False,
    ) -> Pose:
        """Move the point by ``dx, dy, dz`` (m, world); ``t`` seconds, ``wait`` to block."""
        return super().move(dx, dy, dz, t=t, wait=wait)

    def jog(  # type: ignore[override]
        self, vx: float = 0.0, vy: float = 0.0, vz: float = 0.0, t: float = 1.0
    ) -> None:
        """Move the point at ``vx, vy, vz`` (m/s, world) for ``t`` s, in the background."""
        super().jog(vx, vy, vz, t=t)


class PosturalVar(TaskVar):
    """Joint-space posture: reference positions by joint name."""

    _helpers = ("posture", "current", "joints", "set", "move")

    @property
    def posture(self) -> dict[str, float]:
        """The reference position of every joint (rad or m)."""
        return dict(self._proxy.get_reference_posture())

    @property
    def joints(self) -> list[str]:
        """The joint names."""
        return list(self.posture)

    @property
    def current(self) -> dict[str, float]:
        """Where every joint is now (from the latest state)."""
        state = self._client.get_state()
        names = list(state.joint_names)
        offset = len(state.q) - len(names)  # 7 with a floating base
        return {n: float(state.q[offset + i]) for i, n in enumerate(names)}

    def set(self, **joints: float) -> None:
        """New reference positions: ``Postural.set(panda_joint1=0.3, panda_joint4=-2.0)``."""
        if not joints:
            raise CartesioError("name at least one joint: set(joint=value)", task=self.name)
        self._proxy.set_reference_posture({k: float(v) for k, v in joints.items()})

    def move(self, **deltas: float) -> None:
        """Offset reference positions: ``Postural.move(panda_joint1=+0.1)``."""
        posture = self.posture
        unknown = [k for k in deltas if k not in posture]
        if unknown:
            raise CartesioError(
                f"unknown joint '{unknown[0]}'" + _did_you_mean(unknown[0], list(posture)),
                task=self.name,
            )
        self.set(**{k: posture[k] + float(v) for k, v in deltas.items()})

    def __repr__(self) -> str:
        flag = "active" if self.active else "inactive"
        return f"<Postural {self.name}: {flag}, {len(self.joints)} joints>"


def make_task_var(proxy: Any, client: Any) -> TaskVar:
    """The variable class for a task's reference (``client`` gives the robot's state)."""
    classes: dict[Reference, type[TaskVar]] = {
        Reference.POINT: PointVar,
        Reference.POSE: PoseTaskVar,
        Reference.GAZE: PoseTaskVar,
        Reference.POSTURE: PosturalVar,
    }
    return classes.get(reference_of(str(proxy.kind)), TaskVar)(proxy, client)


def _did_you_mean(name: str, candidates: list[str]) -> str:
    matches = close_matches(name, candidates)
    return f" (did you mean '{matches[0]}'?)" if matches else ""


def _is_settable(klass: type, name: str) -> bool:
    prop = getattr(klass, name, None)
    return isinstance(prop, property) and prop.fset is not None
