"""Cartesian admittance on the velocity IK: a pose task yields to what its F/T sensor feels.

The wrench an external push puts on the link (measured by the force/torque sensor between
the link and the arm, its gravity load taken out at switch-on) drives a massless
spring–damper that shifts the task's reference, per world axis::

    D ẋ_c + K x_c = F_ext        (|x_c| <= max_offset; F_ext inside ``deadband`` counts 0)

so a steady push moves the link by ``F_ext / K`` and, released, it returns in about
``D / K`` seconds. ``x_c = [Δp; Δθ]``; the task tracks its reference shifted by it
(:attr:`CartesianTask.reference_offset`), so references, waypoints and every face work
unchanged. The acceleration controller's ``Interaction`` task is the torque-level
counterpart (impedance); this one is for position- or velocity-controlled joints.

The gravity load is taken in the world frame when the module starts (or is switched on):
exact for the force whatever the orientation, for the moment while the link keeps roughly
the orientation it had then.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.backends.base import RobotState
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.tasks.cartesian import CartesianTask

WRENCH = 6
MAX_GAIN = 1e6


def _six(value: Any, what: str, low: float, high: float) -> np.ndarray:
    """One number for every axis, or ``[linear, angular]``, or six, each in [low, high]."""
    if rules.is_real(value):
        values = [value] * WRENCH
    else:
        items = rules.sequence(value, what, 2, WRENCH)
        if len(items) == 2:
            values = [items[0]] * 3 + [items[1]] * 3
        elif len(items) == WRENCH:
            values = list(items)
        else:
            raise CartesioError(f"admittance: {what} takes 1, 2 or 6 numbers, got {len(items)}")
    return np.array([rules.number(v, f"admittance {what}", low, high) for v in values])


class Admittance:
    """Shifts a Cartesian task's reference from its F/T sensor (see the module docstring)."""

    def __init__(
        self,
        ci: CartesianInterface,
        task: str,
        sensor: str,
        stiffness: Any = (200.0, 20.0),
        damping: Any = (100.0, 10.0),
        deadband: Any = (0.5, 0.05),
        max_offset: Any = (0.2, 0.5),
        filter_time: float = 0.01,
        name: str = "admittance",
        enabled: bool = True,
    ) -> None:
        cartesian = ci.get_task(task).task
        if not isinstance(cartesian, CartesianTask):
            raise CartesioError(f"admittance: '{task}' is a {cartesian.kind} task, not a pose one")
        self.frame = ci.robot.frame_id(sensor)  # raises with close matches for unknown links
        self.name = name
        self.task = cartesian
        self.force_sensor, self.torque_sensor = f"{sensor}_force", f"{sensor}_torque"
        self.stiffness = _six(stiffness, "stiffness", 1e-3, MAX_GAIN)
        self.damping = _six(damping, "damping", 1e-3, MAX_GAIN)
        self.deadband = _six(deadband, "deadband", 0.0, 1e4)
        self.max_offset = _six(max_offset, "max_offset", 0.0, 10.0)
        self.filter_time = rules.number(filter_time, "admittance filter_time", 0.0, 1.0)
        self.enabled = bool(enabled)
        self.tare: np.ndarray | None = None  # the gravity load, world axes
        self.wrench = np.zeros(WRENCH)  # the external wrench, filtered, world axes
        self.offset = np.zeros(WRENCH)  # x_c, world axes
        cartesian.reference_offset = np.zeros(WRENCH)

    @classmethod
    def from_options(cls, ci: CartesianInterface, **options: Any) -> Admittance:
        """From YAML: ``task``, ``sensor`` (the link with ``<link>_force``/``_torque``),
        ``stiffness``, ``damping``, ``deadband``, ``max_offset`` (each 1, 2 or 6 numbers)."""
        for key in ("task", "sensor"):
            if key not in options:
                raise CartesioError(f"admittance: name the '{key}'")
        return cls(ci, **options)

    def set_enabled(self, enabled: bool) -> None:
        """On: the gravity load is taken again; off: the shift fades out through ``K/D``."""
        if enabled and not self.enabled:
            self.tare = None
        self.enabled = bool(enabled)

    def measure(self, state: RobotState, robot: Any) -> np.ndarray:
        """The wrench the sensor carries, world axes (MuJoCo's convention: what the arm
        exerts on the link, in the sensor's frame)."""
        sensors = state.sensors
        if self.force_sensor not in sensors or self.torque_sensor not in sensors:
            raise CartesioError(
                f"admittance: no sensor '{self.force_sensor}'/'{self.torque_sensor}' on this "
                "backend (the MuJoCo backend makes them from the robot file's wrist_sensors)"
            )
        rotation = robot.data.oMf[self.frame].rotation
        return np.r_[rotation @ sensors[self.force_sensor], rotation @ sensors[self.torque_sensor]]

    def update(self, ci: CartesianInterface, state: RobotState, dt: float) -> None:
        """One admittance step; writes the task's reference offset (its base axes)."""
        push = np.zeros(WRENCH)
        if self.enabled and state.sensors:
            carried = self.measure(state, ci.robot)
            if self.tare is None:
                self.tare = carried.copy()
            alpha = dt / (self.filter_time + dt)
            self.wrench += alpha * (self.tare - carried - self.wrench)  # F_ext = −Δ(arm on link)
            push = np.sign(self.wrench) * np.maximum(np.abs(self.wrench) - self.deadband, 0.0)
        # implicit Euler of D ẋ + K x = F: stable for any gain and period
        damping = self.damping
        self.offset = (damping * self.offset + dt * push) / (damping + dt * self.stiffness)
        np.clip(self.offset, -self.max_offset, self.max_offset, out=self.offset)
        shift = self.task.reference_offset
        assert shift is not None
        robot, base_id = ci.robot, self.task.base_id
        if robot.is_world(base_id):
            shift[:] = self.offset
            return
        to_base = robot.pose(base_id, -1).rotation.T
        shift[:3] = to_base @ self.offset[:3]
        shift[3:] = to_base @ self.offset[3:]
