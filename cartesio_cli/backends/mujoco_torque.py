"""Torque mode of the MuJoCo backend: the joint actuators become motors at run time.

The scene is built with position servos (and velocity servos on wheels), which is what the
velocity IK commands. A controller that outputs joint torques (``acceleration``) needs
motors instead. MuJoCo's actuator parameters may change between steps, so one model serves
both: :meth:`TorqueActuation.engage` turns every joint actuator into a motor (``gain 1``, no
bias: ``force = ctrl``) limited to the URDF effort and switches MuJoCo's gravity
compensation off (the controller's torque includes gravity); :meth:`release` restores the
servos exactly.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import mujoco
import numpy as np


class TorqueActuation:
    """Switches the joint actuators of a MuJoCo model between servos and torque motors.

    ``actuators`` are the ids of the joint actuators driven by the controller and ``dofs``
    the Pinocchio velocity index of each one's joint; ``effort`` is the URDF effort limit
    per velocity index (0 or infinite: no limit).
    """

    def __init__(
        self, model: Any, actuators: np.ndarray, dofs: np.ndarray, effort: np.ndarray
    ) -> None:
        self.model = model
        self.actuators = actuators
        self.dofs = dofs
        limit = np.asarray(effort, dtype=float)[dofs]
        self.limited = np.isfinite(limit) & (limit > 0.0)
        self.limit = np.where(self.limited, limit, 0.0)
        self.engaged = False
        a = actuators
        self._servo = (
            model.actuator_gainprm[a].copy(),
            model.actuator_biasprm[a].copy(),
            model.actuator_ctrlrange[a].copy(),
            model.actuator_ctrllimited[a].copy(),
            model.body_gravcomp.copy(),
        )

    def engage(self) -> None:
        """Motors from now on (call between steps)."""
        if self.engaged:
            return
        model, a = self.model, self.actuators
        model.actuator_gainprm[a] = 0.0
        model.actuator_gainprm[a, 0] = 1.0
        model.actuator_biasprm[a] = 0.0
        model.actuator_ctrlrange[a, 0] = -self.limit
        model.actuator_ctrlrange[a, 1] = self.limit
        model.actuator_ctrllimited[a] = self.limited.astype(model.actuator_ctrllimited.dtype)
        model.body_gravcomp[:] = 0.0
        self.engaged = True

    def release(self) -> None:
        """The servos again, as built."""
        if not self.engaged:
            return
        model, a = self.model, self.actuators
        gain, bias, ctrlrange, ctrllimited, gravcomp = self._servo
        model.actuator_gainprm[a] = gain
        model.actuator_biasprm[a] = bias
        model.actuator_ctrlrange[a] = ctrlrange
        model.actuator_ctrllimited[a] = ctrllimited
        model.body_gravcomp[:] = gravcomp
        self.engaged = False

    def command(self, data: Any, torque: np.ndarray) -> None:
        """Each motor's torque from ``torque`` (Pinocchio's velocity layout)."""
        data.ctrl[self.actuators] = torque[self.dofs]


def robot_joint_actuators(robot: Any, model: Any) -> Iterator[tuple[int, Any]]:
    """Each actuator on a joint of the robot's model: its id and the Pinocchio joint (the
    others, on joints the model locks, keep their home command)."""
    pm = robot.model
    for aid in range(model.nu):
        if model.actuator_trntype[aid] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        name = model.joint(int(model.actuator_trnid[aid, 0])).name
        if pm.existJointName(name):
            yield aid, pm.joints[pm.getJointId(name)]


def joint_actuators(robot: Any, model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Ids of the actuators on the robot's joints, and each joint's velocity index."""
    pairs = [(aid, int(joint.idx_v)) for aid, joint in robot_joint_actuators(robot, model)]
    return np.array([p[0] for p in pairs], dtype=int), np.array([p[1] for p in pairs], dtype=int)
