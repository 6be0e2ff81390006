"""Contact wrenches for the ``acceleration`` controller: CartesI/O's acceleration-plugin types.

``DynamicFeasibility`` names the contact links; each gets a wrench ``w = [f; τ]`` (6 unknowns,
world axes, at the link's origin; its ``point_contacts`` take a force only, ``τ = 0``) next to
the joint accelerations, and the floating base's six rows of the equations of motion become an
equality above every level::

    M_b q̈ + h_b = Σ J_kbᵀ w_k            (J_k: the link's Jacobian, world-aligned)

``FrictionCone`` keeps a contact's force in a linearised cone (the 5-row pyramid of
CartesI/O, friction ``μ/√2`` per axis, in the link's axes with ``local`` or the world's),
``CoP`` keeps its centre of pressure in a rectangle of the link's sole, ``NormalTorque`` its
twist about the sole's normal within what friction holds there, ``ForceLimits``
bounds the wrench and a ``Force`` task pulls it towards a reference (zero: the smallest
forces that do the job), with its weight, at its level. The velocity IK refuses them all.
The rows are written by :class:`~cartesio_cli.controllers.acceleration.AccelerationController`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind
from cartesio_cli.tasks.base import InequalityConstraint, Task, builtin_type

WRENCH = 6
MAX_FORCE = 1e5  # N (and N·m): larger limits are a typo


def _links(value: Any, key: str) -> list[str]:
    items = rules.sequence(value, key, 1, 16)
    names = [rules.name(item, f"{key}[{i}]") for i, item in enumerate(items)]
    if len(set(names)) != len(names):
        raise CartesioError(f"{key} names a link twice: {names}")
    return names


def _interval(value: Any, key: str) -> tuple[float, float]:
    low, high = rules.vector(value, key, 2, 10.0)
    if not low < high:
        raise CartesioError(f"{key} must be [low, high] with low < high, got {[low, high]}")
    return float(low), float(high)


def _wrench(value: Any, key: str) -> np.ndarray:
    return rules.vector(value, key, WRENCH, MAX_FORCE)


class ContactItem:
    """What every contact type shares: the link it acts on (checked against the robot)."""

    dynamics_level: ClassVar[bool] = True
    spec: TaskSpec
    kind: str
    link: str
    frame: int

    def _link(self, spec: TaskSpec, robot: RobotModel, key: str = "link") -> None:
        self.link = spec.params[key]
        try:
            self.frame = robot.frame_id(self.link)
        except CartesioError as exc:
            raise spec.error(exc.message, key, suggestions=exc.suggestions) from None


class DynamicFeasibilityConstraint(InequalityConstraint):
    """The floating base's equations of motion with the contacts' wrenches (module doc)."""

    kind = TaskKind.DYNAMIC_FEASIBILITY
    dynamics_level = True

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        if not robot.floating_base:
            raise spec.error("DynamicFeasibility needs a floating-base robot", "type")
        self.contacts: list[str] = spec.params["contacts"]
        self.frames = []
        for name in self.contacts:
            try:
                self.frames.append(robot.frame_id(name))
            except CartesioError as exc:
                raise spec.error(exc.message, "contacts", suggestions=exc.suggestions) from None
        if not spec.params["dynamics"]:
            raise spec.error(
                "dynamics: false (force distribution only) is not supported: the controller "
                "solves for accelerations and wrenches together",
                "dynamics",
            )
        self.points: list[str] = spec.params["point_contacts"]
        strays = [name for name in self.points if name not in self.contacts]
        if strays:
            raise spec.error(
                f"point_contacts {strays} are not among the contacts {self.contacts}",
                "point_contacts",
            )


class FrictionConeConstraint(ContactItem, InequalityConstraint):
    """A contact force in the pyramid ``|f_x|, |f_y| <= μ/√2 f_z``, ``f_z >= 0``."""

    kind = TaskKind.FRICTION_CONE
    dynamics_level = True
    ROWS = 5

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self._link(spec, robot)
        self.friction: float = spec.params["friction_coeff"]
        self.local: bool = spec.params["local"]

    def rows(self, rotation: np.ndarray) -> np.ndarray:
        """``C`` with ``C f <= 0`` for the world force ``f``; ``rotation``: the link's."""
        mu = self.friction / math.sqrt(2.0)
        cone = np.array(
            [[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu], [0, 0, -1.0]]
        )
        return cone @ rotation.T if self.local else cone


class SoleItem(ContactItem, InequalityConstraint):
    """What the sole's rows share: the link and its rectangle ``x_limits × y_limits`` (the
    link's axes, m); ``rows(rotation)`` (``ROWS`` × 6) with ``C w <= 0`` for the world
    wrench ``w``."""

    dynamics_level = True
    ROWS: ClassVar[int]

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self._link(spec, robot)
        self.x_limits: tuple[float, float] = spec.params["x_limits"]
        self.y_limits: tuple[float, float] = spec.params["y_limits"]

    def rows(self, rotation: np.ndarray) -> np.ndarray:
        """The rows on the world wrench, for the link's ``rotation``."""
        raise NotImplementedError


class CopConstraint(SoleItem):
    """A sole's centre of pressure in ``x_limits × y_limits`` (the link's axes, at its
    origin): ``x_l f_z <= −τ_y <= x_u f_z`` and ``y_l f_z <= τ_x <= y_u f_z``."""

    kind = TaskKind.COP
    ROWS = 4

    def rows(self, rotation: np.ndarray) -> np.ndarray:
        """``C`` (4 × 6) with ``C w <= 0`` for the world wrench ``w``."""
        (xl, xu), (yl, yu) = self.x_limits, self.y_limits
        local = np.zeros((4, WRENCH))  # on [f; τ] in the link's axes
        local[0, [2, 4]] = [-xu, -1.0]  # −τ_y − x_u f_z <= 0
        local[1, [2, 4]] = [xl, 1.0]  # x_l f_z + τ_y <= 0
        local[2, [2, 3]] = [-yu, 1.0]  # τ_x − y_u f_z <= 0
        local[3, [2, 3]] = [yl, -1.0]  # y_l f_z − τ_x <= 0
        return local @ _to_local(rotation)


def _to_local(rotation: np.ndarray) -> np.ndarray:
    """The 6 × 6 map of a world-axes wrench to the link's axes (``rotation``: the link's)."""
    rotate = np.zeros((WRENCH, WRENCH))
    rotate[:3, :3] = rotate[3:, 3:] = rotation.T
    return rotate


class NormalTorqueConstraint(SoleItem):
    """The moment about a sole's normal within what friction at the corners of its
    rectangle holds (CartesI/O's ``NormalTorque``; the rectangle's contact wrench cone,
    Caron, Pham and Nakamura, ICRA 2015). About the rectangle's centre, with half sizes
    ``X``, ``Y`` and the friction ``μ`` per tangent axis (``μ/√2``, the pyramid of
    :class:`FrictionConeConstraint`)::

        τ_z >= −μ(X+Y) f_z + |Y f_x − μ τ_x| + |X f_y − μ τ_y|
        τ_z <=  μ(X+Y) f_z − |Y f_x + μ τ_x| − |X f_y + μ τ_y|

    Without it a sole carrying no weight could still twist the robot about the normal.
    """

    kind = TaskKind.NORMAL_TORQUE
    ROWS = 8

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self.friction: float = spec.params["friction_coeff"]

    def rows(self, rotation: np.ndarray) -> np.ndarray:
        """``C`` (8 × 6) with ``C w <= 0`` for the world wrench ``w``; ``rotation``: the
        link's."""
        (xl, xu), (yl, yu) = self.x_limits, self.y_limits
        X, Y, cx, cy = (xu - xl) / 2, (yu - yl) / 2, (xu + xl) / 2, (yu + yl) / 2
        mu = self.friction / math.sqrt(2.0)
        centred = np.zeros((self.ROWS, WRENCH))  # on [f; τ] about the centre, link axes
        k = 0
        for sz in (-1.0, 1.0):  # τ_z >= τ_min (sz −1), τ_z <= τ_max (sz +1)
            for s1 in (-1.0, 1.0):
                for s2 in (-1.0, 1.0):
                    centred[k] = [s1 * Y, s2 * X, -mu * (X + Y), sz * s1 * mu, sz * s2 * mu, sz]
                    k += 1
        # the moment about the centre c = (cx, cy, 0): τ_c = τ − c × f
        shift = np.eye(WRENCH)
        shift[3, 2], shift[4, 2] = -cy, cx
        shift[5, 0], shift[5, 1] = cy, -cx
        return centred @ shift @ _to_local(rotation)


class ForceLimitsConstraint(ContactItem, InequalityConstraint):
    """Bounds ``min <= w <= max`` on a contact's wrench (world axes)."""

    kind = TaskKind.FORCE_LIMITS
    dynamics_level = True

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self._link(spec, robot)
        self.low: np.ndarray = spec.params["min"]
        self.high: np.ndarray = spec.params["max"]
        if np.any(self.low > self.high):
            raise spec.error(f"min must be <= max on every axis: {self.low} > {self.high}")


class ForceTask(ContactItem, Task):
    """A contact's wrench towards ``force_reference`` (the wrench the contact exerts on the
    robot, world axes; zero by default), with the task's weight: rows ``w = w_ref`` on the
    wrench unknowns (no joint rows: ``J`` is zero)."""

    kind = TaskKind.FORCE
    full_size = WRENCH
    constant_jacobian = True

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self._link(spec, robot)
        self.force_reference = np.zeros(WRENCH)
        self.wrench = np.zeros(WRENCH)  # the contact's wrench at the last solve

    def compute(self) -> None:
        self.e[:] = self.force_reference - self.wrench


_LINK = Key(rules.name, help="the contact link")
FORCE_TYPE = builtin_type(
    ForceTask,
    Reference.NONE,
    keys={"link": _LINK},
    summary="a contact's wrench towards a reference (acceleration controller)",
    force_reference=True,
)
DYNAMIC_FEASIBILITY_TYPE = builtin_type(
    DynamicFeasibilityConstraint,
    Reference.NONE,
    keys={
        "contacts": Key(_links, help="the links in contact, each with a wrench"),
        "point_contacts": Key(
            lambda v, k: _links(v, k) if v else [],
            [],
            "the contacts that touch at a point (the link's origin): a force, no moment",
        ),
        "dynamics": Key(rules.boolean, True, "the joint accelerations enter the equations"),
    },
    summary="the floating base's equations of motion with the contact wrenches",
)
FRICTION_CONE_TYPE = builtin_type(
    FrictionConeConstraint,
    Reference.NONE,
    keys={
        "link": _LINK,
        "friction_coeff": Key(lambda v, k: rules.positive(v, k, 10.0), 1.0, "friction μ"),
        "local": Key(rules.boolean, False, "the cone's axis is the link's z (else world z)"),
    },
    summary="a contact force within its linearised friction cone",
)
_SOLE = {
    "link": _LINK,
    "x_limits": Key(_interval, help="the sole's extent along the link's x [m]"),
    "y_limits": Key(_interval, help="the sole's extent along the link's y [m]"),
}
COP_TYPE = builtin_type(
    CopConstraint,
    Reference.NONE,
    keys=_SOLE,
    summary="a flat foot's centre of pressure within its sole",
)
NORMAL_TORQUE_TYPE = builtin_type(
    NormalTorqueConstraint,
    Reference.NONE,
    keys={
        **_SOLE,
        "friction_coeff": Key(lambda v, k: rules.positive(v, k, 10.0), help="friction μ"),
    },
    summary="a flat foot's twist about its normal within what friction holds",
)
FORCE_LIMITS_TYPE = builtin_type(
    ForceLimitsConstraint,
    Reference.NONE,
    keys={
        "link": _LINK,
        "min": Key(_wrench, help="lower bound of the wrench (world axes)"),
        "max": Key(_wrench, help="upper bound of the wrench (world axes)"),
        "local": Key(rules.boolean, False, "CartesI/O's (which does not use it): world axes"),
    },
    summary="bounds on a contact's wrench",
)
