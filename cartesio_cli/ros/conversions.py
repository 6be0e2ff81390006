"""Conversions between cartesio's data (SE3, snapshots, command arguments) and ROS messages.

Incoming messages become JSON-friendly command arguments (``{"position", "quaternion"}``
dicts, lists of numbers) and are *validated by the control loop* when the command is applied,
exactly like any other command; outgoing messages are built from immutable snapshots.
"""

from __future__ import annotations

import array
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Time
from cartesio_msgs.msg import State, TaskProperties, TaskState
from geometry_msgs.msg import Point, Pose, Twist, Wrench
from sensor_msgs.msg import JointState

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot


def doubles(values: Iterable[float] | np.ndarray) -> array.array[float]:
    """A ``float64[]`` field value (array of type 'd', assigned without per-element checks)."""
    if isinstance(values, np.ndarray):
        out = array.array("d")
        out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
        return out
    return array.array("d", values)


def stamp_now() -> Time:
    """The wall-clock time as a message stamp (servers and clients share the host clock)."""
    ns = time.time_ns()
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# ---------------------------------------------------------------------- poses and twists
def pose_msg(pose: pin.SE3) -> Pose:
    """An SE3 as a Pose (quaternion xyzw)."""
    q = pin.Quaternion(pose.rotation)
    msg = Pose()
    p = pose.translation
    msg.position.x, msg.position.y, msg.position.z = float(p[0]), float(p[1]), float(p[2])
    msg.orientation.x, msg.orientation.y = float(q.x), float(q.y)
    msg.orientation.z, msg.orientation.w = float(q.z), float(q.w)
    return msg


def pose_from_msg(msg: Pose) -> pin.SE3:
    """A Pose from a trusted source (the server's own state) as an SE3."""
    o = msg.orientation
    q = pin.Quaternion(o.w, o.x, o.y, o.z)
    if q.norm() > 0:
        q.normalize()
    return pin.SE3(q.matrix(), np.array([msg.position.x, msg.position.y, msg.position.z]))


def pose_args(msg: Pose) -> dict[str, list[float]]:
    """A Pose as a command's pose argument (checked for finiteness and unit norm by the loop)."""
    p, o = msg.position, msg.orientation
    return {"position": [p.x, p.y, p.z], "quaternion": [o.x, o.y, o.z, o.w]}


def twist_msg(values: Sequence[float] | np.ndarray) -> Twist:
    """``[v, ω]`` as a Twist."""
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = (float(x) for x in values[:3])
    msg.angular.x, msg.angular.y, msg.angular.z = (float(x) for x in values[3:6])
    return msg


def twist_list(msg: Twist) -> list[float]:
    """A Twist as ``[vx, vy, vz, wx, wy, wz]``."""
    lin, ang = msg.linear, msg.angular
    return [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]


def wrench_list(msg: Wrench) -> list[float]:
    """A Wrench as ``[fx, fy, fz, τx, τy, τz]``."""
    f, t = msg.force, msg.torque
    return [f.x, f.y, f.z, t.x, t.y, t.z]


def wrench_msg(values: Sequence[float] | np.ndarray) -> Wrench:
    """Six numbers ``[f; τ]`` as a Wrench."""
    msg = Wrench()
    msg.force.x, msg.force.y, msg.force.z = (float(v) for v in values[:3])
    msg.torque.x, msg.torque.y, msg.torque.z = (float(v) for v in values[3:6])
    return msg


def point_msg(values: Sequence[float] | np.ndarray) -> Point:
    """Three numbers as a Point."""
    return Point(x=float(values[0]), y=float(values[1]), z=float(values[2]))


# ---------------------------------------------------------------------- joints
@dataclass(frozen=True)
class JointLayout:
    """Where each actuated joint's position and velocity live in ``q`` and ``v``."""

    names: tuple[str, ...]
    q_index: np.ndarray
    v_index: np.ndarray
    continuous: np.ndarray  # nq == 2 joints (cos, sin): position is atan2(sin, cos)

    @classmethod
    def of(cls, robot: RobotModel) -> JointLayout:
        """The layout of a robot's actuated joints (velocity order)."""
        model = robot.model
        q_index, v_index, continuous = [], [], []
        for name in robot.joint_names:
            joint = model.joints[model.getJointId(name)]
            q_index.append(joint.idx_q)
            v_index.append(joint.idx_v)
            continuous.append(joint.nq == 2)
        return cls(
            tuple(robot.joint_names),
            np.asarray(q_index, dtype=int),
            np.asarray(v_index, dtype=int),
            np.asarray(continuous, dtype=bool),
        )

    def positions(self, q: np.ndarray) -> np.ndarray:
        """Actuated joint positions from a full configuration."""
        out = q[self.q_index].astype(float)
        if self.continuous.any():
            idx = self.q_index[self.continuous]
            out[self.continuous] = np.arctan2(q[idx + 1], q[idx])
        return out

    def velocities(self, v: np.ndarray) -> np.ndarray:
        """Actuated joint velocities from the full velocity."""
        return v[self.v_index]


def posture_args(msg: JointState, task: str) -> dict[str, float]:
    """A JointState reference as a posture argument (names and positions must pair up)."""
    names, positions = list(msg.name), list(msg.position)
    if not names:
        raise CartesioError("a posture reference needs joint names", task=task)
    if len(names) != len(positions):
        raise CartesioError(
            f"a posture reference has {len(names)} names but {len(positions)} positions",
            task=task,
        )
    if len(set(names)) != len(names):
        raise CartesioError("a posture reference names a joint twice", task=task)
    return {str(n): float(p) for n, p in zip(names, positions, strict=True)}


def posture_msg(posture: dict[str, float], stamp: Time) -> JointState:
    """A posture (joint name -> position) as a JointState."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(posture)
    msg.position = doubles(list(posture.values()))
    return msg


# ---------------------------------------------------------------------- state
def task_state_msg(task: TaskSnapshot, stamp: Time | None = None) -> TaskState:
    """One task of a snapshot as a TaskState message (poses in ``header.frame_id``)."""
    msg = TaskState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = task.base_link
    msg.name = task.name
    msg.type = task.kind
    msg.active = bool(task.active)
    msg.task_lambda = float(task.lambda_)
    msg.weight = doubles(task.weight)
    msg.error = doubles(task.error)
    msg.base_link = task.base_link
    msg.distal_link = task.distal_link
    msg.control_mode = task.control_mode
    msg.state = task.state
    if task.pose is not None and task.reference is not None:
        msg.has_pose = True
        msg.pose = pose_msg(task.pose)
        msg.reference = pose_msg(task.reference)
        if task.velocity_reference is not None:
            msg.velocity_reference = twist_msg(task.velocity_reference)
    if task.posture_reference is not None:
        msg.posture_names = list(task.posture_reference)
        msg.posture_reference = doubles(list(task.posture_reference.values()))
    if task.force_reference is not None:
        msg.force_reference = doubles(task.force_reference)
    return msg


def state_msg(snapshot: Snapshot, stamp: Time) -> State:
    """A snapshot as the ``state`` topic's message."""
    msg = State()
    msg.header.stamp = stamp
    msg.tick = int(snapshot.tick)
    msg.time = float(snapshot.time)
    msg.controller = snapshot.controller
    msg.joint_names = list(snapshot.joint_names)
    msg.q = doubles(snapshot.q)
    msg.v = doubles(snapshot.v)
    msg.com = point_msg(snapshot.com)
    msg.tasks = [task_state_msg(t, stamp) for t in snapshot.tasks.values()]
    msg.solver_status = snapshot.solver_status
    msg.compute_time = float(snapshot.compute_time)
    return msg


def task_snapshot_from_msg(msg: TaskState) -> TaskSnapshot:
    """The inverse of :func:`task_state_msg`."""
    posture = (
        {str(n): float(p) for n, p in zip(msg.posture_names, msg.posture_reference, strict=True)}
        if msg.posture_names
        else None
    )
    return TaskSnapshot(
        name=msg.name,
        kind=msg.type,
        active=bool(msg.active),
        lambda_=float(msg.task_lambda),
        weight=np.asarray(msg.weight, dtype=float),
        error=np.asarray(msg.error, dtype=float),
        base_link=msg.base_link,
        distal_link=msg.distal_link,
        control_mode=msg.control_mode,
        state=msg.state,
        pose=pose_from_msg(msg.pose) if msg.has_pose else None,
        reference=pose_from_msg(msg.reference) if msg.has_pose else None,
        velocity_reference=np.asarray(twist_list(msg.velocity_reference)) if msg.has_pose else None,
        posture_reference=posture,
        force_reference=(
            np.asarray(msg.force_reference, dtype=float) if len(msg.force_reference) else None
        ),
    )


def snapshot_from_msg(msg: State) -> Snapshot:
    """A ``state`` message as a runtime :class:`Snapshot` (without link frames)."""
    return Snapshot(
        tick=int(msg.tick),
        time=float(msg.time),
        controller=msg.controller,
        q=np.asarray(msg.q, dtype=float),
        v=np.asarray(msg.v, dtype=float),
        joint_names=list(msg.joint_names),
        com=np.array([msg.com.x, msg.com.y, msg.com.z]),
        tasks={t.name: task_snapshot_from_msg(t) for t in msg.tasks},
        solver_status=msg.solver_status,
        compute_time=float(msg.compute_time),
    )


def properties_msg(task: TaskSnapshot) -> TaskProperties:
    """A task's settings as a TaskProperties message."""
    return TaskProperties(
        name=task.name,
        type=task.kind,
        active=bool(task.active),
        task_lambda=float(task.lambda_),
        weight=doubles(task.weight),
        size=len(task.weight),
        base_link=task.base_link,
        distal_link=task.distal_link,
        control_mode=task.control_mode,
        state=task.state,
    )


def pose_error(pose: pin.SE3, goal: pin.SE3) -> tuple[float, float]:
    """Position error norm (m) and orientation error angle (rad) of ``pose`` from ``goal``."""
    position = float(np.linalg.norm(pose.translation - goal.translation))
    rotation = goal.rotation.T @ pose.rotation
    cos = max(-1.0, min(1.0, 0.5 * (float(np.trace(rotation)) - 1.0)))
    return position, float(math.acos(cos))
