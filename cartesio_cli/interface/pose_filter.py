"""The online reference filter of a Cartesian task: jerk-limited, time-optimal (Ruckig).

Conventions (poses, twists, rotation vectors): see :mod:`cartesio_cli.interface.trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import ruckig

from cartesio_cli.interface.motion_limits import MotionLimits
from cartesio_cli.interface.so3 import jacobian_rate, left_jacobian, orthonormalized

__all__ = ["OnlinePoseFilter"]

Vector = npt.NDArray[np.float64]

_DOFS = 6
_ZERO6 = [0.0] * _DOFS
_MAX_ANGULAR_DRIFT = 0.002  # re-anchor when rotation-vector and angular rates differ this much
_SETTLED_DRIFT = 1e-9  # the same once the goal is reached


def _per_dof(linear: float, angular: float) -> list[float]:
    """A Ruckig limit vector: ``linear`` for the 3 position DoFs, ``angular`` for the others."""
    return [float(linear)] * 3 + [float(angular)] * 3


class OnlinePoseFilter:
    """Jerk-limited, time-optimal online filter of a pose reference, built on Ruckig.

    Ruckig moves six coordinates: the world position and the rotation vector ``r`` of the
    reference orientation ``R = exp3(r) R0`` about an anchor rotation ``R0``.  Whenever a
    target is set (or :meth:`brake` is called) the anchor becomes the current reference
    orientation, the current angular velocity and acceleration become the rotation-vector
    rates (exact at ``r = 0``) and the target becomes ``log3(R_target R0^T)``, whose norm is
    <= pi: the short way.  Retargeting while moving keeps velocity and acceleration continuous.

    For a rotation about a fixed axis (a move from rest that Ruckig phase-synchronises, see
    :class:`MotionLimits`) ``r`` stays on that axis and its rates *are* the angular
    velocity and acceleration.  On curved rotations they drift apart as ``|r|`` grows, so the
    filter re-anchors (and Ruckig replans from the same state) whenever they differ by more
    than 0.2 % of the limits.  See :class:`MotionLimits` for what the limits bound.  Should
    Ruckig's synchronisation fail numerically (rare, on some states reached while moving), the
    move continues with each DoF planned on its own.

    Typical use, once per control period::

        filt = OnlinePoseFilter(0.001, MotionLimits(), robot_pose)
        filt.set_target(goal)          # any time, also while moving
        reference = filt.step()        # then feed reference and filt.velocity() to the task
    """

    def __init__(self, dt: float, limits: MotionLimits, initial: pin.SE3) -> None:
        """Create a filter at rest at ``initial``, advancing ``dt`` seconds per :meth:`step`."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite positive number, got {dt!r}")
        self._dt = float(dt)
        self._otg = ruckig.Ruckig(_DOFS, self._dt)
        self._input = ruckig.InputParameter(_DOFS)
        self._output = ruckig.OutputParameter(_DOFS)
        self._limits = MotionLimits()
        self._anchor: Vector = np.eye(3)
        self._reference = pin.SE3.Identity()
        self._twist: Vector = np.zeros(_DOFS)
        self._acceleration: Vector = np.zeros(_DOFS)
        self._target: pin.SE3 | None = None
        self._settled = True
        # The twist last asked of the velocity interface, as given (None: not in velocity
        # control, or limits changed since): asked again every tick, it costs one comparison.
        self._velocity_request: Vector | None = None
        #: Moves planned so far (a new target, velocity or brake; also a reset): what a client
        #: resending the same target must not increase.
        self.plans = 0
        self.set_limits(limits)
        self.reset(initial)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def limits(self) -> MotionLimits:
        """A copy of the limits in use (change them with :meth:`set_limits`)."""
        return replace(self._limits)

    def set_limits(self, limits: MotionLimits) -> None:
        """Use new limits from the next :meth:`step` on (the current motion is replanned)."""
        limits.validate()
        self._limits = replace(limits)
        self._velocity_request = None  # a twist asked again is clipped to the new limits
        self._input.max_velocity = _per_dof(limits.max_linear_velocity, limits.max_angular_velocity)
        self._input.max_acceleration = _per_dof(
            limits.max_linear_acceleration, limits.max_angular_acceleration
        )
        self._input.max_jerk = _per_dof(limits.max_linear_jerk, limits.max_angular_jerk)

    def reset(self, pose: pin.SE3, twist: Vector | None = None) -> None:
        """Jump to ``pose`` and hold it: at rest, or moving with ``twist`` and zero acceleration.

        A non-zero ``twist`` (world frame) lets a caller hand a moving reference over, e.g.
        before :meth:`brake`; unless told otherwise the filter then returns to ``pose``.
        """
        self._anchor = orthonormalized(pose.rotation)
        self._reference = pin.SE3(self._anchor, np.array(pose.translation, dtype=float))
        self._twist = np.zeros(_DOFS) if twist is None else np.array(twist, float).reshape(_DOFS)
        self._acceleration = np.zeros(_DOFS)
        self._target = pin.SE3(self._reference)
        self._input.current_position = [*self._reference.translation, 0.0, 0.0, 0.0]
        self._start_move(ruckig.ControlInterface.Position, _ZERO6)
        self._otg.reset()
        self._settled = not self._twist.any()

    def set_target(self, pose: pin.SE3) -> None:
        """Move to ``pose`` (reached at rest), continuing smoothly from the current motion."""
        self._target = pin.SE3(pose)
        self._start_move(ruckig.ControlInterface.Position, _ZERO6)

    def set_target_velocity(self, twist: Vector) -> None:
        """Reach the world-frame twist ``[v, w]`` within the acceleration and jerk limits.

        Uses Ruckig's velocity interface; each component is clipped to its velocity limit.
        The reference then keeps that twist until the next target; calling this again with
        the same twist (e.g. every period) does not replan.
        """
        request = np.asarray(twist, dtype=float).reshape(_DOFS)
        if self._velocity_request is not None and np.array_equal(request, self._velocity_request):
            return
        limits = np.array(self._input.max_velocity)
        target = np.clip(request, -limits, limits)
        velocity_control = self._input.control_interface == ruckig.ControlInterface.Velocity
        if not (velocity_control and np.array_equal(target, self._input.target_velocity)):
            self._target = None
            self._start_move(ruckig.ControlInterface.Velocity, target.tolist())
        self._velocity_request = request.copy()

    def brake(self) -> None:
        """Decelerate to rest as fast as the acceleration and jerk limits allow, then hold.

        Same as ``set_target_velocity(zeros)``; :meth:`set_target` starts moving again.
        """
        self.set_target_velocity(np.zeros(_DOFS))

    def step(self) -> pin.SE3:
        """Advance one control period and return the new reference pose."""
        self._settled = self._update() == ruckig.Result.Finished
        self._output.pass_to_input(self._input)
        self._read_state()
        # Once a goal is reached, re-anchor for any drift: a constant commanded twist is then
        # tracked exactly (the rotation vector grows along a fixed axis).
        if self._angular_drift() > (_SETTLED_DRIFT if self._settled else _MAX_ANGULAR_DRIFT):
            self._reanchor()
        return self.pose()

    def pose(self) -> pin.SE3:
        """A copy of the current reference pose."""
        return pin.SE3(self._reference)

    def velocity(self) -> Vector:
        """Twist ``[v, w]`` of the reference (world frame, see the module docstring)."""
        return self._twist.copy()

    def acceleration(self) -> Vector:
        """Time derivative of :meth:`velocity`."""
        return self._acceleration.copy()

    def is_settled(self) -> bool:
        """True once the reference has reached its goal.

        That is: at rest at the target pose, at the twist of :meth:`set_target_velocity`, or
        at rest after :meth:`brake`.  Updated by :meth:`step`, false right after a new goal.
        """
        return self._settled

    def _start_move(self, interface: ruckig.ControlInterface, velocity: list[float]) -> None:
        """Plan a new move from now: to the target pose or (velocity interface) ``velocity``."""
        self.plans += 1
        self._input.control_interface = interface
        self._velocity_request = None
        self._input.synchronization = ruckig.Synchronization.Phase
        self._input.target_velocity = velocity
        self._input.target_acceleration = _ZERO6
        self._reanchor()
        self._settled = False

    def _update(self) -> ruckig.Result:
        """One Ruckig update; falls back to unsynchronised DoFs if synchronisation fails.

        Ruckig's time synchronisation very rarely fails numerically on states reached while
        moving; each DoF is then planned alone (still limited and smooth) until the next move.
        """
        try:
            result = self._otg.update(self._input, self._output)
        except ruckig.RuckigError:
            if self._input.synchronization == ruckig.Synchronization.No:
                raise
            self._input.synchronization = ruckig.Synchronization.No
            result = self._otg.update(self._input, self._output)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"Ruckig could not compute the pose trajectory: {result}")
        return result

    def _read_state(self) -> None:
        """Reference pose, twist and acceleration from the Ruckig state."""
        position = np.array(self._input.current_position)
        velocity = np.array(self._input.current_velocity)
        acceleration = np.array(self._input.current_acceleration)
        r, r_dot = position[3:], velocity[3:]
        jacobian = left_jacobian(r)
        self._reference.translation = position[:3]
        self._reference.rotation = pin.exp3(r) @ self._anchor
        velocity[3:] = jacobian @ r_dot
        acceleration[3:] = jacobian @ acceleration[3:] + jacobian_rate(left_jacobian, r, r_dot)
        self._twist, self._acceleration = velocity, acceleration

    def _angular_drift(self) -> float:
        """Largest gap between angular and rotation-vector rates, relative to the limits.

        Infinite once ``|r| > pi``, so that long rotations under velocity control re-anchor too.
        """
        if np.linalg.norm(self._input.current_position[3:]) > math.pi:
            return math.inf
        velocity_gap = np.abs(self._twist[3:] - self._input.current_velocity[3:]).max()
        acceleration_gap = np.abs(
            self._acceleration[3:] - self._input.current_acceleration[3:]
        ).max()
        return float(
            max(
                velocity_gap / self._limits.max_angular_velocity,
                acceleration_gap / self._limits.max_angular_acceleration,
            )
        )

    def _reanchor(self) -> None:
        """Make the current reference orientation the anchor (``r = 0``) without moving.

        At ``r = 0`` the left Jacobian is the identity and its rate term vanishes, so the
        world angular velocity and acceleration become the rotation-vector rates.
        """
        self._anchor = orthonormalized(self._reference.rotation)
        state = self._input
        state.current_position = [*state.current_position[:3], 0.0, 0.0, 0.0]
        state.current_velocity = self._twist.tolist()
        state.current_acceleration = self._acceleration.tolist()
        if self._target is not None:
            rotation_vector = pin.log3(self._target.rotation @ self._anchor.T)
            state.target_position = [*self._target.translation, *rotation_vector]
