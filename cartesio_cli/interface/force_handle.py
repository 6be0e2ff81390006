"""The force API of the handles whose task takes a wrench reference (``Interaction``,
``Force``: types whose registry record sets ``force_reference``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.interface.reference_handles import CartesianHandle
from cartesio_cli.interface.task_handle import HandleHost, TaskHandle
from cartesio_cli.tasks.references import ForceReferenced

WRENCH = 6


class ForceReferenceMixin(TaskHandle):
    """``set_force_reference`` / ``get_force_reference`` on a task with ``force_reference``
    (:func:`~cartesio_cli.interface.handles.make_handle` checks the task class)."""

    def __init__(self, ci: HandleHost, task: Any) -> None:
        super().__init__(ci, task)
        self._wrench_task = cast(ForceReferenced, task)

    def set_force_reference(self, wrench: Sequence[float]) -> None:
        """``[f_x f_y f_z τ_x τ_y τ_z]`` (N, N·m, world axes): for ``Interaction`` the wrench
        the link exerts on what it touches, for ``Force`` the one its contact takes."""
        values = rules.vector(wrench, "wrench", WRENCH, rules.MAX_FORCE_REFERENCE, task=self.name)
        self._wrench_task.force_reference[:] = values

    def get_force_reference(self) -> np.ndarray:
        """The force reference (world axes)."""
        return self._wrench_task.force_reference.copy()

    def write_force_row(self, out: np.ndarray) -> None:
        """The force reference into ``out`` (a snapshot row's block, each tick)."""
        out[:] = self._wrench_task.force_reference


class ImpedanceHandle(ForceReferenceMixin, CartesianHandle):
    """An ``Interaction`` task: a Cartesian task's API and the force reference."""


class WrenchHandle(ForceReferenceMixin, TaskHandle):
    """A ``Force`` task: the force reference on a contact's wrench."""


#: The handle of a force-referenced task, by the handle its reference alone would get.
WITH_FORCE: dict[type[TaskHandle], type[TaskHandle]] = {
    CartesianHandle: ImpedanceHandle,
    TaskHandle: WrenchHandle,
}
