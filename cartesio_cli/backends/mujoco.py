"""MuJoCo backend: the robot simulated with contacts, joint position servos and wheel motors.

The scene comes from the robot file (:mod:`cartesio_cli.backends.mujoco_scene`). Everything
that crosses the backend boundary is in Pinocchio's layout for the :class:`RobotModel`:

* ``q``: floating base ``[x, y, z, qx, qy, qz, qw]`` (MuJoCo's free joint stores ``w`` first),
  then the joints in Pinocchio order (mapped by name; MuJoCo's order may differ).
* ``v``: floating base twist in the base frame ``[v_lin, w]`` (MuJoCo's free-joint ``qvel``
  holds the linear velocity in the world frame and the angular velocity in the body frame),
  then the joint velocities.

:meth:`MujocoBackend.write` sets the position servos to ``q_ref`` and the wheel motors to the
wheel entries of ``v_ref``; :meth:`MujocoBackend.step` runs as many physics steps as fit in
the control period. Joints that the robot model locks (``exclude_joints``) are held at home.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from cartesio_cli.backends.base import RobotState
from cartesio_cli.backends.mujoco_home import FREE_JOINT_NAME, home_ctrl, home_state
from cartesio_cli.backends.mujoco_obstacles import ObstacleSlots
from cartesio_cli.backends.mujoco_options import MujocoOptions
from cartesio_cli.backends.mujoco_scene import build_scene
from cartesio_cli.backends.mujoco_torque import (
    TorqueActuation,
    joint_actuators,
    robot_joint_actuators,
)
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import Obstacle
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.scene import SceneObject, scene_objects_from_list

__all__ = ["MujocoBackend", "home_joint_values"]

_OBJ = mujoco.mjtObj


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.array([q[1], q[2], q[3], q[0]])


def _xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.array([q[3], q[0], q[1], q[2]])


def _se3(pos: np.ndarray, quat_wxyz: np.ndarray) -> pin.SE3:
    quat = pin.Quaternion(*(float(x) for x in quat_wxyz))  # constructor is (w, x, y, z)
    return pin.SE3(quat.normalized().matrix(), np.array(pos, dtype=float))


def home_joint_values(robot: RobotModel) -> dict[str, float]:
    """Home position of every URDF joint by name, including joints the model locks.

    Locked joints (``exclude_joints``) take the SRDF home state and ``home_overrides``; the
    model's joints take ``robot.q_home`` (continuous ``(cos, sin)`` joints as an angle).
    """
    config = robot.config
    values: dict[str, float] = {}
    if robot.srdf is not None and config.home:
        values.update(robot.srdf.group_states.get(config.home, {}))
    values.update(config.home_overrides)
    model = robot.model
    first = 2 if robot.floating_base else 1
    for jid in range(first, model.njoints):
        joint, iq = model.joints[jid], model.joints[jid].idx_q
        if joint.nq == 1:
            values[model.names[jid]] = float(robot.q_home[iq])
        elif joint.nq == 2 and joint.nv == 1:
            values[model.names[jid]] = math.atan2(robot.q_home[iq + 1], robot.q_home[iq])
    return values


@dataclass(frozen=True)
class _JointMap:
    """Index arrays between Pinocchio's (q, v) and MuJoCo's (qpos, qvel) for 1-dof joints."""

    pin_q: np.ndarray
    pin_v: np.ndarray
    mj_q: np.ndarray
    mj_v: np.ndarray
    # continuous joints (Pinocchio (cos, sin), MuJoCo angle)
    pin_q2: np.ndarray
    pin_v2: np.ndarray
    mj_q2: np.ndarray
    mj_v2: np.ndarray


def _joint_map(robot: RobotModel, model: mujoco.MjModel) -> _JointMap:
    """Match every Pinocchio joint with the MuJoCo joint of the same name."""
    one: list[tuple[int, int, int, int]] = []
    two: list[tuple[int, int, int, int]] = []
    pm = robot.model
    for jid in range(2 if robot.floating_base else 1, pm.njoints):
        name, joint = pm.names[jid], pm.joints[jid]
        mid = mujoco.mj_name2id(model, _OBJ.mjOBJ_JOINT, name)
        if mid < 0:
            raise ValueError(f"MuJoCo scene lacks joint '{name}' of the robot model")
        row = (joint.idx_q, joint.idx_v, int(model.jnt_qposadr[mid]), int(model.jnt_dofadr[mid]))
        if joint.nq == 1:
            one.append(row)
        elif joint.nq == 2 and joint.nv == 1:
            two.append(row)
        else:
            raise ValueError(f"joint '{name}': unsupported joint type for the MuJoCo backend")

    def column(rows: list[tuple[int, int, int, int]], k: int) -> np.ndarray:
        return np.array([r[k] for r in rows], dtype=int)

    return _JointMap(*(column(one, k) for k in range(4)), *(column(two, k) for k in range(4)))


@dataclass(frozen=True)
class _ActuatorMap:
    """Which actuators take ``q_ref`` (position servos) and which take ``v_ref`` (wheels)."""

    pos_act: np.ndarray
    pos_q: np.ndarray
    cont_act: np.ndarray  # position servos on continuous joints: q_ref is (cos, sin)
    cont_q: np.ndarray
    vel_act: np.ndarray
    vel_v: np.ndarray


def _actuator_map(robot: RobotModel, model: mujoco.MjModel) -> _ActuatorMap:
    """Route each joint actuator to its Pinocchio index; others (locked joints) keep home."""
    pos: list[tuple[int, int]] = []
    cont: list[tuple[int, int]] = []
    vel: list[tuple[int, int]] = []
    for aid, joint in robot_joint_actuators(robot, model):
        if model.actuator_biasprm[aid, 1] != 0:  # position servo: bias -kp * q
            (pos if joint.nq == 1 else cont).append((aid, joint.idx_q))
        else:
            vel.append((aid, joint.idx_v))

    def split(rows: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
        return np.array([r[0] for r in rows], dtype=int), np.array([r[1] for r in rows], dtype=int)

    return _ActuatorMap(*split(pos), *split(cont), *split(vel))


class MujocoBackend:
    """A :class:`RobotModel` simulated in MuJoCo (implements the backend protocol).

    ``objects`` default to the robot file's ``scene:`` list. The simulation starts at the
    robot's home posture, its floating base placed on the floor. ``feedback`` tells the control
    loop whether to feed the measured state back into the controller (open loop otherwise);
    the backend only stores it. Runs are deterministic: same commands, same trajectory.

    ``gravity_feedforward`` adds the model's ideal gravity (and Coriolis) torque on top of the
    servos, like a robot's firmware would: ``True`` for every joint, or regular expressions
    of joint names (e.g. ``["j_arm.*"]``: arms only; legs in contact carry loads that this
    free-floating-model torque does not describe). Default: the robot file's
    ``mujoco.gravity_feedforward`` patterns; without them pure position servos, which sag
    under load by ``torque / kp``.
    """

    name = "mujoco"
    simulated = True  # a SimulatedBackend: ground truth, contacts, a model to render

    def __init__(
        self,
        robot: RobotModel,
        objects: list[SceneObject] | None = None,
        feedback: bool = False,
        gravity_feedforward: bool | Sequence[str] | None = None,
    ) -> None:
        self.robot = robot
        self.feedback = feedback
        try:
            self.options = MujocoOptions.from_dict(robot.config.mujoco)
            self.objects = (
                scene_objects_from_list(robot.config.scene) if objects is None else objects
            )
        except CartesioError as exc:
            raise exc.located(file=robot.config.source) from None
        self.model = build_scene(
            robot.config.urdf,
            robot.floating_base,
            home_joint_values(robot),
            self.options,
            self.objects,
        )
        self.data = mujoco.MjData(self.model)
        self._joints = _joint_map(robot, self.model)
        self._actuators = _actuator_map(robot, self.model)
        self._torque = TorqueActuation(
            self.model, *joint_actuators(robot, self.model), robot.model.effortLimit
        )
        self._free_q, self._free_v = self._free_joint_addresses()
        self.base_body = self._base_body()
        self.qpos_home = self._home_qpos()
        self.ctrl_home = home_ctrl(self.model, self.qpos_home)
        self._sensors = self._sensor_slices()
        if gravity_feedforward is None:  # default: the robot file's `gravity_feedforward`
            gravity_feedforward = list(self.options.gravity_feedforward) or False
        self._ff_dofs = self._feedforward_dofs(gravity_feedforward)
        self._track_contacts = False
        self._contacts: dict[tuple[str, str], np.ndarray] | None = None
        self._geom_body_names = [
            self.model.body(int(b)).name for b in self.model.geom_bodyid
        ]  # contact bookkeeping runs every step: no name lookups there
        self._obstacles = ObstacleSlots(self.model, self.data)
        self.reset()

    # ------------------------------------------------------------------ construction
    def _free_joint_addresses(self) -> tuple[int, int]:
        if not self.robot.floating_base:
            return -1, -1
        jid = mujoco.mj_name2id(self.model, _OBJ.mjOBJ_JOINT, FREE_JOINT_NAME)
        return int(self.model.jnt_qposadr[jid]), int(self.model.jnt_dofadr[jid])

    def _base_body(self) -> int:
        """Id of the robot's root body (the floating base, or the first link of an arm)."""
        if self._free_q >= 0:
            jid = mujoco.mj_name2id(self.model, _OBJ.mjOBJ_JOINT, FREE_JOINT_NAME)
            return int(self.model.jnt_bodyid[jid])
        return 1  # the URDF root link: the robot is the world's first child

    def _home_qpos(self) -> np.ndarray:
        """Home keyframe with the base at q_home's x, y and orientation, standing on the floor."""
        qpos = home_state(self.model)
        if self._free_q < 0:
            return qpos
        q_home = self.robot.q_home
        base_quat = _xyzw_to_wxyz(q_home[3:7])
        a = self._free_q
        qpos[a : a + 2] = q_home[0:2]
        qpos[a + 3 : a + 7] = base_quat / np.linalg.norm(base_quat)
        qpos[a + 2] += self._floor_gap(qpos)
        return qpos

    def _floor_gap(self, qpos: np.ndarray) -> float:
        """Lift that brings the lowest robot collision geom's bounding box onto z = 0.

        Only needed when the home orientation is not level (the scene builder already placed
        a level base exactly): the bounding-box estimate is then conservative.
        """
        if np.allclose(qpos[self._free_q + 3 : self._free_q + 7], [1.0, 0.0, 0.0, 0.0]):
            return 0.0
        data = mujoco.MjData(self.model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        lows = [
            float(data.geom_xpos[g][2] - self.model.geom_rbound[g])
            for g in range(self.model.ngeom)
            if self._is_robot_collider(g)
        ]
        return -min(lows) if lows else 0.0

    def _is_robot_collider(self, geom: int) -> bool:
        body = int(self.model.geom_bodyid[geom])
        robot_root = int(self.model.body_rootid[self.base_body])
        touches = self.model.geom_contype[geom] != 0 or self.model.geom_conaffinity[geom] != 0
        return body > 0 and int(self.model.body_rootid[body]) == robot_root and bool(touches)

    def _feedforward_dofs(self, joints: bool | Sequence[str]) -> np.ndarray:
        """MuJoCo dofs of the model's joints that get the gravity feedforward torque."""
        if joints is False:
            return np.zeros(0, dtype=int)
        patterns = (".*",) if joints is True else tuple(joints)
        dofs = [
            int(self.model.jnt_dofadr[mujoco.mj_name2id(self.model, _OBJ.mjOBJ_JOINT, name)])
            for name in self.robot.joint_names
            if any(re.fullmatch(p, name) for p in patterns)
        ]
        if not dofs:
            raise ValueError(f"gravity_feedforward: {patterns} match no joint of the robot")
        return np.array(sorted(dofs), dtype=int)

    def _sensor_slices(self) -> dict[str, slice]:
        m = self.model
        return {
            m.sensor(i).name: slice(int(m.sensor_adr[i]), int(m.sensor_adr[i] + m.sensor_dim[i]))
            for i in range(m.nsensor)
        }

    # ------------------------------------------------------------------ protocol
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics timestep [s]."""
        return float(self.model.opt.timestep)

    def reset(self) -> None:
        """Back to the home posture at rest, servos holding it, time zero."""
        self._torque.release()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.qpos_home
        self.data.ctrl[:] = self.ctrl_home
        self._obstacles.restore()
        mujoco.mj_forward(self.model, self.data)
        if self._track_contacts:
            self._contacts = self._sum_contacts(self.data)

    def show_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Simulate exactly these run-time obstacles (solid, drawn) from the next step on."""
        self._obstacles.show(obstacles)

    def read(self) -> RobotState:
        """Measured q, v (Pinocchio layout) and every sensor by name."""
        return RobotState(self.time, self.measured_q(), self.measured_v(), self.sensors())

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray, torque: np.ndarray | None = None) -> None:
        """Servo targets from ``q_ref``, wheel speeds from ``v_ref`` (Pinocchio layout); with
        ``torque`` (size nv) the joint actuators are torque motors instead (torque mode, see
        :mod:`.mujoco_torque`) and the references are not used."""
        if q_ref.shape != (self.robot.nq,) or v_ref.shape != (self.robot.nv,):
            raise ValueError(
                f"write: expected q_ref ({self.robot.nq},) and v_ref ({self.robot.nv},), "
                f"got {q_ref.shape} and {v_ref.shape}"
            )
        if torque is not None:
            if torque.shape != (self.robot.nv,):
                raise ValueError(f"write: expected torque ({self.robot.nv},), got {torque.shape}")
            if not self._torque.engaged:
                self._torque.engage()
                self.data.qfrc_applied[self._ff_dofs] = 0.0  # no feed-forward on motors
            self._torque.command(self.data, torque)
            return
        self._torque.release()
        a, ctrl = self._actuators, self.data.ctrl
        ctrl[a.pos_act] = q_ref[a.pos_q]
        if a.cont_act.size:
            ctrl[a.cont_act] = np.arctan2(q_ref[a.cont_q + 1], q_ref[a.cont_q])
        ctrl[a.vel_act] = v_ref[a.vel_v]

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` (at least one physics step).

        Each physics step is split as ``mj_step2`` (actuation, contacts, integration) then
        ``mj_step1`` (kinematics, velocity sensors): between steps, body poses, ``qfrc_bias``
        and position/velocity sensors describe the current ``qpos``/``qvel``, not the state
        one step earlier as after a plain ``mj_step``. RK4 cannot be split: it runs
        ``mj_step`` and one ``mj_forward`` at the end.
        """
        model, data = self.model, self.data
        steps = self.steps_per(dt)
        if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            for _ in range(steps):
                self._apply_feedforward()
                mujoco.mj_step(model, data)
            mujoco.mj_forward(model, data)
            if self._track_contacts:
                self._contacts = self._sum_contacts(data)
            return
        for _ in range(steps):
            self._apply_feedforward()
            mujoco.mj_step2(model, data)
            if self._track_contacts:
                self._contacts = self._sum_contacts(data)
            mujoco.mj_step1(model, data)

    def _apply_feedforward(self) -> None:
        """Ideal gravity (and Coriolis) torque on the selected joints, from the model."""
        if self._ff_dofs.size and not self._torque.engaged:
            self.data.qfrc_applied[self._ff_dofs] = self.data.qfrc_bias[self._ff_dofs]

    def steps_per(self, dt: float) -> int:
        """Physics steps in a control period ``dt``."""
        return max(1, round(dt / self.model.opt.timestep))

    # ------------------------------------------------------------------ measurements
    def measured_q(self) -> np.ndarray:
        """Configuration in Pinocchio's layout."""
        j, qpos = self._joints, self.data.qpos
        q = np.zeros(self.robot.nq)
        if self._free_q >= 0:
            a = self._free_q
            q[0:3] = qpos[a : a + 3]
            q[3:7] = _wxyz_to_xyzw(qpos[a + 3 : a + 7])
        q[j.pin_q] = qpos[j.mj_q]
        angles = qpos[j.mj_q2]
        q[j.pin_q2], q[j.pin_q2 + 1] = np.cos(angles), np.sin(angles)
        return q

    def measured_v(self) -> np.ndarray:
        """Velocity in Pinocchio's layout (base twist in the base frame)."""
        j, qvel = self._joints, self.data.qvel
        v = np.zeros(self.robot.nv)
        if self._free_v >= 0:
            a = self._free_v
            flat = np.empty(9)
            mujoco.mju_quat2Mat(flat, self.data.qpos[self._free_q + 3 : self._free_q + 7])
            v[0:3] = flat.reshape(3, 3).T @ qvel[a : a + 3]  # world -> base frame (qpos, exact)
            v[3:6] = qvel[a + 3 : a + 6]  # already in the base frame
        v[j.pin_v] = qvel[j.mj_v]
        v[j.pin_v2] = qvel[j.mj_v2]
        return v

    def sensors(self) -> dict[str, np.ndarray]:
        """Every sensor reading by name (``<link>_force``, ``<link>_torque``, ``imu_*``)."""
        return {name: self.data.sensordata[s].copy() for name, s in self._sensors.items()}

    def body_pose(self, name: str) -> pin.SE3:
        """World pose of a MuJoCo body (a URDF link, or a scene object)."""
        bid = mujoco.mj_name2id(self.model, _OBJ.mjOBJ_BODY, name)
        if bid < 0:
            raise KeyError(f"no body '{name}' in the MuJoCo scene")
        return _se3(self.data.xpos[bid], self.data.xquat[bid])

    def base_pose(self) -> pin.SE3:
        """World pose of the robot's root body."""
        return _se3(self.data.xpos[self.base_body], self.data.xquat[self.base_body])

    def object_poses(self) -> dict[str, pin.SE3]:
        """Ground-truth world pose of every scene object."""
        return {obj.name: self.body_pose(obj.name) for obj in self.objects}

    def contact_forces(self) -> dict[tuple[str, str], np.ndarray]:
        """Contact forces summed per body pair, as ``{(body1, body2): force}``.

        ``force`` (world frame, N) is what ``body1`` exerts on ``body2``; the floor and fixed
        objects belong to ``world``. A robot standing on the floor has entries
        ``("world", <foot>)`` with positive z.

        Constraint forces only match the contact list at the end of ``mj_step2`` (the next
        ``mj_step1`` rebuilds the contacts, not their forces), so from the first call on they
        are summed there, every step; the first call itself uses a scratch copy of the data.
        """
        if self._contacts is None:
            self._track_contacts = True
            scratch = mujoco.MjData(self.model)
            mujoco.mj_copyData(scratch, self.model, self.data)
            mujoco.mj_forward(self.model, scratch)
            return self._sum_contacts(scratch)
        return {pair: force.copy() for pair, force in self._contacts.items()}

    def _sum_contacts(self, d: Any) -> dict[tuple[str, str], np.ndarray]:
        m, body_of, n = self.model, self._geom_body_names, d.ncon
        totals: dict[tuple[str, str], np.ndarray] = {}
        if n == 0:
            return totals
        wrenches = np.zeros((n, 6))
        for i in range(n):
            mujoco.mj_contactForce(m, d, i, wrenches[i])
        # contact frame -> world: the frame's rows are the contact axes
        forces = np.einsum("nji,nj->ni", d.contact.frame.reshape(n, 3, 3), wrenches[:, :3])
        for (g1, g2), force in zip(d.contact.geom.tolist(), forces, strict=True):
            key = (body_of[g1], body_of[g2])
            totals[key] = totals[key] + force if key in totals else force
        return totals

    def contact_bodies(self, other: str = "world") -> set[str]:
        """Bodies touching ``other`` (by default the floor and the fixed objects)."""
        names: set[str] = set()
        for b1, b2 in self.contact_forces():
            if b1 == other:
                names.add(b2)
            elif b2 == other:
                names.add(b1)
        return names

    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Teleport the robot to ``q`` (and ``v``), Pinocchio layout; servos hold ``q``."""
        j, qpos, qvel = self._joints, self.data.qpos, self.data.qvel
        if self._free_q >= 0:
            a = self._free_q
            qpos[a : a + 3] = q[0:3]
            qpos[a + 3 : a + 7] = _xyzw_to_wxyz(q[3:7])
        qpos[j.mj_q] = q[j.pin_q]
        qpos[j.mj_q2] = np.arctan2(q[j.pin_q2 + 1], q[j.pin_q2])
        qvel[:] = 0.0
        v = np.zeros(self.robot.nv) if v is None else v
        mujoco.mj_kinematics(self.model, self.data)
        if self._free_v >= 0:
            a = self._free_v
            qvel[a : a + 3] = self.data.xmat[self.base_body].reshape(3, 3) @ v[0:3]
            qvel[a + 3 : a + 6] = v[3:6]
        qvel[j.mj_v] = v[j.pin_v]
        qvel[j.mj_v2] = v[j.pin_v2]
        self.write(q, v)
        mujoco.mj_forward(self.model, self.data)

    def joint_positions(self) -> Mapping[str, float]:
        """Measured position of every MuJoCo 1-dof joint by name (locked joints included)."""
        m = self.model
        one_dof = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        return {
            m.joint(j).name: float(self.data.qpos[m.jnt_qposadr[j]])
            for j in range(m.njnt)
            if int(m.jnt_type[j]) in one_dof
        }
