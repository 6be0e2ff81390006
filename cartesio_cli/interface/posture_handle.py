"""The handle of joint-space posture tasks: references by joint name."""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import close_matches
from cartesio_cli.interface.task_handle import HandleHost, TaskHandle
from cartesio_cli.tasks.references import PostureReferenced


class PosturalHandle(TaskHandle):
    """Joint-space posture: references by joint name."""

    ptask: PostureReferenced

    def __init__(self, ci: HandleHost, task: Any) -> None:
        super().__init__(ci, task)
        self.ptask = task
        self._layout: tuple[object, list[str], np.ndarray] | None = None

    def set_reference_posture(self, posture: dict[str, float]) -> None:
        """New reference positions for the named joints (others keep theirs)."""
        robot = self._ci.robot
        model = robot.model
        updates: list[tuple[int, float]] = []
        for joint, value in rules.mapping(posture, "posture", task=self.name).items():
            rules.name(joint, "a joint name", task=self.name)
            if joint not in robot.joint_names:
                raise self._error(
                    f"unknown joint '{joint}'",
                    suggestions=close_matches(str(joint), robot.joint_names),
                )
            value = rules.number(value, f"joint '{joint}' position", task=self.name)
            iv = robot.dof_index(joint)
            lo, hi = robot.q_lower[iv], robot.q_upper[iv]
            if not lo <= value <= hi:
                raise self._error(f"joint '{joint}': {value} is outside its limits [{lo}, {hi}]")
            updates.append((model.joints[model.getJointId(joint)].idx_q, float(value)))
        for index, value in updates:
            self.ptask.reference[index] = value

    def get_reference_posture(self) -> dict[str, float]:
        """The reference position of every joint."""
        return self._posture(self.ptask.reference)

    def write_posture_row(self, out: np.ndarray) -> None:
        """The reference positions of :meth:`get_reference_posture`, in its order, into
        ``out`` (a snapshot row's posture block, filled each tick by the control process)."""
        np.take(self.ptask.reference, self._posture_layout()[1], out=out)

    def get_current_posture(self) -> dict[str, float]:
        """The position of every joint now."""
        return self._posture(self._ci.robot.q)

    def _posture(self, q: np.ndarray) -> dict[str, float]:
        names, indices = self._posture_layout()
        return dict(zip(names, q[indices].tolist(), strict=True))

    def _posture_layout(self) -> tuple[list[str], np.ndarray]:
        """Names and configuration indices of the one-coordinate joints (cached: the snapshot
        asks for the posture every tick)."""
        robot = self._ci.robot
        cached = self._layout
        if cached is None or cached[0] is not robot:
            model = robot.model
            joints = [(n, model.joints[model.getJointId(n)]) for n in robot.joint_names]
            names = [n for n, j in joints if j.nq == 1]
            indices = np.array([j.idx_q for _, j in joints if j.nq == 1], dtype=int)
            cached = self._layout = (robot, names, indices)
        return cached[1], cached[2]
