"""Cartesian pose task: a link's 6-D pose relative to a base link (or the world)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cartesio_cli import validation as rules
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import builtin_type
from cartesio_cli.tasks.link import LinkTask, link_keys
from cartesio_cli.tasks.singularity import (
    SINGULARITY_KEYS,
    SingularityGuard,
    check_singularity_keys,
    link_guard,
)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class CartesianTask(LinkTask):
    """Pose of ``distal_link`` in ``base_link``; rows are [linear xyz, angular xyz].

    The error is expressed in the base frame: position ``p_ref - p`` and orientation
    ``log3(R_ref Rᵀ)`` (the rotation vector from the current to the reference orientation),
    scaled by ``orientation_gain``.

    With ``lower_singularity_threshold`` and ``hard_stop_singularity_threshold`` its velocity
    toward a singularity is slowed down and stopped (:mod:`cartesio_cli.tasks.singularity`).
    """

    kind = TaskKind.CARTESIAN
    full_size = 6

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        if self.distal_id == self.base_id:
            raise spec.error("distal_link and base_link are the same frame", "distal_link")
        self.gains[3:] = spec.params["orientation_gain"]
        self._e_linear, self._e_angular = self.e[:3], self.e[3:]
        # The distal link's world pose, read in place each tick (views of the model's).
        self._position, rotation = robot.world_pose_views(self.distal_id)
        self._rotation_t = rotation.T
        # The reference's arrays, kept while it is the same object (views of it: keeping
        # the object keeps them valid; a new reference is looked up again).
        self._held: pin.SE3 | None = None
        self._ref_position, self._ref_rotation = np.zeros(3), np.eye(3)
        self.reference = self.current_pose()
        self.velocity_reference = self.v_ff  # the feed-forward twist, written by the interface
        self.velocity_guard: SingularityGuard | None = link_guard(self, self.base_id)
        #: A feedback module's shift of the reference, ``[Δp; Δθ]`` in the base frame (the
        #: admittance's yield): the task tracks ``(p_ref + Δp, exp3(Δθ) R_ref)``.
        self.reference_offset: np.ndarray | None = None

    def set_base(self, base_link: str) -> None:
        """Express the task in another base link, keeping the reference still in the world."""
        new_id = self.check_link("base_link", base_link)
        guard = link_guard(self, new_id)  # another chain of joints
        robot = self.robot
        world_ref = robot.pose(self.base_id, -1) * self.reference
        self.base_id, self.base_link = new_id, base_link
        self.reference = robot.pose(new_id, -1).actInv(world_ref)
        self.velocity_guard = guard

    def safety_status(self) -> str | None:
        """Says the task is slowed down or stopped near a singularity, while it is."""
        guard = self.velocity_guard
        return guard.status(self.label) if guard is not None and self.active else None

    def reset_reference(self) -> None:
        self.reference = self.current_pose()
        self.velocity_reference[:] = 0.0

    def compute(self) -> None:
        ref = self.reference
        if ref is not self._held:
            self._held, self._ref_position, self._ref_rotation = ref, ref.translation, ref.rotation
        robot = self.robot
        if robot.is_world(self.base_id):  # the distal link's own Jacobian and pose
            self.J[:] = pin.getFrameJacobian(robot.model, robot.data, self.distal_id, _LWA)
            position, rotation_t = self._position, self._rotation_t
        else:
            self.J[:] = robot.jacobian(self.distal_id, self.base_id)
            pose = robot.pose(self.distal_id, self.base_id)
            position, rotation_t = pose.translation, pose.rotation.T
        np.subtract(self._ref_position, position, out=self._e_linear)
        offset = self.reference_offset
        if offset is None:
            self._e_angular[:] = pin.log3(self._ref_rotation.dot(rotation_t))
            return
        self._e_linear += offset[:3]
        shifted = pin.exp3(offset[3:]).dot(self._ref_rotation)
        self._e_angular[:] = pin.log3(shifted.dot(rotation_t))


TASK_TYPE = builtin_type(
    CartesianTask,
    Reference.POSE,
    keys={
        **link_keys("the link whose pose is controlled", "the frame the pose is expressed in"),
        "orientation_gain": Key(
            lambda v, k: rules.number(v, k, 0.0), 1.0, "gain of the angular rows"
        ),
        **SINGULARITY_KEYS,
    },
    summary="a link's 6-D pose relative to a base link",
    check=check_singularity_keys,
)
