"""``RobotModel``: kinematics of a fixed- or floating-base robot on Pinocchio."""

from __future__ import annotations

from functools import cached_property

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError, unknown_name_error
from cartesio_cli.robot.config import ExtraFrame, RobotConfig
from cartesio_cli.robot.srdf import Srdf

WORLD = "world"
FLOATING_BASE_NAMES = tuple(f"VIRTUALJOINT_{i}" for i in range(1, 7))
FLOATING_BASE_ALIASES = tuple(f"reference@v{i}" for i in range(6))

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.ReferenceFrame.WORLD


#: A reference may be at most this many robot sizes from the task's current pose.
REFERENCE_RADIUS_FACTOR = 10.0


class RobotModel:
    """A robot's kinematic model and its current state.

    Velocities live in Pinocchio's tangent space (size ``nv``): for a floating base the first
    six entries are the base twist in the base frame (``VIRTUALJOINT_1..6``). Poses and
    Jacobians are computed for the state given to :meth:`update`.
    """

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.srdf = Srdf.load(config.srdf) if config.srdf else None
        root = pin.JointModelFreeFlyer() if config.floating_base else None
        try:
            full = (
                pin.buildModelFromUrdf(str(config.urdf), root)
                if root is not None
                else pin.buildModelFromUrdf(str(config.urdf))
            )
        except (RuntimeError, ValueError) as exc:
            raise CartesioError(f"cannot load URDF: {exc}", file=config.urdf) from None
        q_home_full = self._home_configuration(full)
        self.model = self._reduce(full, q_home_full)
        self._add_frames()
        self.data = self.model.createData()
        self.floating_base = config.floating_base
        self.nq, self.nv = self.model.nq, self.model.nv
        self.dof_names = self._dof_names()
        self._dof_index = {n: i for i, n in enumerate(self.dof_names)}
        if self.floating_base:
            self._dof_index.update({a: i for i, a in enumerate(FLOATING_BASE_ALIASES)})
        self.q_home = self._project_home(full, q_home_full)
        self._setup_limits()
        self._place_on_ground()
        self.q = self.q_home.copy()
        self.v = np.zeros(self.nv)
        self._com_valid = False
        self._world_frames: dict[int, bool] = {}  # frame id -> is_world(frame)
        self.update(self.q)
        self.size = self._size()
        #: Farthest a task may be sent from where it is in one reference (m): beyond, the
        #: reference is a mistake (a mm/m mix-up), not a target.
        self.reference_radius = REFERENCE_RADIUS_FACTOR * self.size

    def _size(self) -> float:
        """The robot's extent at home: the largest distance between two of its links (m)."""
        points = np.array([self.data.oMf[i].translation for i in range(self.model.nframes)])
        extent = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        return max(extent, 0.1)

    # ------------------------------------------------------------------ construction
    def _home_configuration(self, model: pin.Model) -> np.ndarray:
        q = pin.neutral(model)
        values: dict[str, float] = {}
        if self.config.home:
            states = self.srdf.group_states if self.srdf else {}
            if self.config.home not in states:
                raise unknown_name_error(
                    "SRDF group_state",
                    self.config.home,
                    states,
                    key="home",
                    file=self.config.source,
                )
            values.update(states[self.config.home])
        values.update(self.config.home_overrides)
        for name, value in values.items():
            if not model.existJointName(name):
                continue  # SRDF states may name joints this URDF variant lacks
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 1:
                q[joint.idx_q] = value
            elif joint.nq == 2 and joint.nv == 1:  # continuous joint: (cos, sin)
                q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        return q

    def _reduce(self, model: pin.Model, q_home: np.ndarray) -> pin.Model:
        locked = []
        for name in self.config.exclude_joints:
            if not model.existJointName(name):
                raise unknown_name_error(
                    "joint",
                    name,
                    list(model.names)[1:],
                    key="exclude_joints",
                    file=self.config.source,
                )
            locked.append(model.getJointId(name))
        return pin.buildReducedModel(model, locked, q_home) if locked else model

    def _project_home(self, full: pin.Model, q_full: np.ndarray) -> np.ndarray:
        q = pin.neutral(self.model)
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            src = full.joints[full.getJointId(self.model.names[jid])]
            q[joint.idx_q : joint.idx_q + joint.nq] = q_full[src.idx_q : src.idx_q + src.nq]
        return q

    def _dof_names(self) -> list[str]:
        names: list[str] = []
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            if jid == 1 and self.config.floating_base:
                names += FLOATING_BASE_NAMES
            elif joint.nv == 1:
                names.append(self.model.names[jid])
            else:
                names += [f"{self.model.names[jid]}_{k}" for k in range(joint.nv)]
        return names

    def _setup_limits(self) -> None:
        """Per-dof position limits (±inf where unlimited) and velocity limits."""
        m = self.model
        self.q_lower = np.full(self.nv, -np.inf)
        self.q_upper = np.full(self.nv, np.inf)
        self.v_max = np.full(self.nv, np.inf)
        continuous = set(self.config.continuous_joints)
        for name in continuous | set(self.config.position_limits):
            if not m.existJointName(name):
                raise unknown_name_error(
                    "joint",
                    name,
                    self.dof_names,
                    file=self.config.source,
                    key="continuous_joints" if name in continuous else "position_limits",
                )
        limited_v, limited_q = [], []
        for jid in range(1, m.njoints):
            joint, name = m.joints[jid], m.names[jid]
            if joint.nv != 1 or (jid == 1 and self.floating_base):
                continue
            iv = joint.idx_v
            self.v_max[iv] = m.velocityLimit[iv] if m.velocityLimit[iv] > 0 else np.inf
            if joint.nq != 1 or name in continuous:
                continue
            lo, hi = self.config.position_limits.get(
                name, (m.lowerPositionLimit[joint.idx_q], m.upperPositionLimit[joint.idx_q])
            )
            if lo == hi == 0.0:  # a revolute joint with no <limit>: treat as continuous
                continue
            self.q_lower[iv], self.q_upper[iv] = lo, hi
            limited_v.append(iv)
            limited_q.append(joint.idx_q)
        vel = self.config.velocity_limits
        if isinstance(vel, int | float):
            actuated = slice(6 if self.floating_base else 0, None)
            self.v_max[actuated] = float(vel)
        elif isinstance(vel, dict):
            for name, value in vel.items():
                self.v_max[self.dof_index(str(name))] = float(value)
        self.limited_v = np.array(limited_v, dtype=int)
        self.limited_q = np.array(limited_q, dtype=int)
        # Clamp the home posture into the limits it may sit on or slightly beyond.
        self.q_home[self.limited_q] = np.clip(
            self.q_home[self.limited_q], self.q_lower[self.limited_v], self.q_upper[self.limited_v]
        )

    def _add_frames(self) -> None:
        """The robot file's extra ``frames``, as operational frames of the model.

        A frame may hang from another extra frame: they are added parents first.
        """
        source = self.config.source
        pending = dict(self.config.frames)
        for name in pending:
            if self.model.existFrame(name):
                raise CartesioError(
                    f"frame '{name}' already exists in the URDF", key=f"frames.{name}", file=source
                )
        while pending:
            ready = [n for n, f in pending.items() if self.model.existFrame(f.parent)]
            if not ready:
                orphans = [n for n, f in pending.items() if f.parent not in pending]
                if not orphans:  # each pending frame hangs from another pending one
                    raise CartesioError(
                        f"frames {sorted(pending)} hang from each other in a loop",
                        key=f"frames.{next(iter(pending))}",
                        file=source,
                    )
                known = [f.name for f in self.model.frames] + list(self.config.frames)
                name = orphans[0]
                raise unknown_name_error(
                    "parent link", pending[name].parent, known, key=f"frames.{name}", file=source
                )
            for name in ready:
                self._add_frame(name, pending.pop(name))

    def _add_frame(self, name: str, frame: ExtraFrame) -> None:
        parent_id = self.model.getFrameId(frame.parent)
        parent = self.model.frames[parent_id]
        local = pin.SE3(pin.rpy.rpyToMatrix(np.array(frame.rpy)), np.array(frame.xyz))
        self.model.addFrame(
            pin.Frame(
                name,
                parent.parentJoint,
                parent_id,
                parent.placement * local,
                pin.FrameType.OP_FRAME,
            )
        )

    def _place_on_ground(self) -> None:
        if not (self.floating_base and self.config.ground_frames):
            return
        self.update(self.q_home)
        heights = [self.frame_pose(f).translation[2] for f in self.config.ground_frames]
        self.q_home[2] -= min(heights)

    # ------------------------------------------------------------------ names
    @cached_property
    def frame_names(self) -> list[str]:
        """Every frame (links, joints, fixed frames) plus ``world``."""
        return [WORLD] + [f.name for f in self.model.frames if f.name != "universe"]

    @cached_property
    def joint_names(self) -> list[str]:
        """Actuated joint names (without the floating base), in velocity order."""
        return [n for n in self.dof_names if n not in FLOATING_BASE_NAMES]

    def dof_index(self, name: str) -> int:
        """Velocity index of a joint (or ``VIRTUALJOINT_k`` / ``reference@vk``)."""
        try:
            return self._dof_index[name]
        except KeyError:
            raise unknown_name_error("joint", name, self.dof_names) from None

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id; ``-1`` for ``world``."""
        if name == WORLD:
            return -1
        if not self.model.existFrame(name):
            raise unknown_name_error("link", name, self.frame_names)
        return int(self.model.getFrameId(name))

    def has_frame(self, name: str) -> bool:
        """Whether ``name`` is ``world`` or a frame of the model."""
        return name == WORLD or self.model.existFrame(name)

    # ------------------------------------------------------------------ state
    def update(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Set the configuration (and velocity) and compute frame poses and Jacobians."""
        self.q = q
        if v is not None:
            self.v = v
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self._com_valid = False

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """``q ⊕ v·dt`` on the configuration manifold."""
        return pin.integrate(self.model, q, v * dt)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Tangent vector taking ``q0`` to ``q1``."""
        return pin.difference(self.model, q0, q1)

    # ------------------------------------------------------------------ kinematics
    def frame_pose(self, name: str) -> pin.SE3:
        """World pose of a frame (identity for ``world``)."""
        fid = self.frame_id(name)
        return pin.SE3.Identity() if fid < 0 else self.data.oMf[fid].copy()

    def is_world(self, frame: int) -> bool:
        """Whether frame id ``frame`` is the world: ``-1``, or a frame fixed to the universe
        at its origin with its axes (a fixed-base robot's root link). Cached per frame."""
        if frame < 0:
            return True
        known = self._world_frames.get(frame)
        if known is None:
            placed = self.model.frames[frame]
            known = self._world_frames[frame] = int(placed.parentJoint) == 0 and bool(
                placed.placement == pin.SE3.Identity()
            )
        return known

    def pose(self, distal: int, base: int) -> pin.SE3:
        """Pose of frame id ``distal`` in frame id ``base`` (``-1`` is the world)."""
        world_distal = self.data.oMf[distal] if distal >= 0 else pin.SE3.Identity()
        if self.is_world(base):
            return world_distal.copy()
        return self.data.oMf[base].actInv(world_distal)

    def world_pose_views(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Translation and rotation of frame id ``frame`` in the world, as views of the
        model's own arrays: every :meth:`update` refreshes them in place (per-tick readers
        keep them instead of copying the pose each tick). Read them, never write them."""
        pose = self.data.oMf[frame]
        return pose.translation, pose.rotation

    def jacobian(self, distal: int, base: int) -> np.ndarray:
        """6×nv Jacobian of the twist of ``distal`` relative to ``base``, in ``base`` axes.

        The linear part is the velocity of the distal origin seen from the base frame.
        """
        if self.is_world(base):
            return pin.getFrameJacobian(self.model, self.data, distal, _LWA)
        # The relative spatial velocity (world frame) of the two links' joints, moved to the
        # distal origin in base axes: the action of (R_base, p_distal)⁻¹. At that point it
        # is ṗ_d − ṗ_b − ω_b × (p_d − p_b), the velocity seen from the base frame.
        model, data = self.model, self.data
        relative = pin.getFrameJacobian(model, data, distal, _WORLD)
        relative -= pin.getFrameJacobian(model, data, base, _WORLD)
        frame = pin.SE3(data.oMf[base].rotation, data.oMf[distal].translation)
        return frame.toActionMatrixInverse() @ relative

    def com(self) -> np.ndarray:
        """Centre of mass in the world frame."""
        self._update_com()
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        """3×nv Jacobian of the centre of mass (world frame)."""
        self._update_com()
        return self.data.Jcom

    def _update_com(self) -> None:
        if not self._com_valid:
            # The joint placements and Jacobians of update() are those of self.q: the variant
            # without q reuses them instead of running the forward kinematics again.
            pin.jacobianCenterOfMass(self.model, self.data, False)
            self._com_valid = True

    # ------------------------------------------------------------------ limits
    def limit_violation(self, q: np.ndarray, v: np.ndarray, tol: float = 1e-9) -> tuple[int, int]:
        """Number of joints beyond their position limits and beyond their velocity limits."""
        ql = q[self.limited_q]
        pos = int(
            np.count_nonzero(ql < self.q_lower[self.limited_v] - tol)
            + np.count_nonzero(ql > self.q_upper[self.limited_v] + tol)
        )
        vel = int(np.count_nonzero(np.abs(v) > self.v_max * (1 + 1e-9) + tol))
        return pos, vel
