"""A compliant, admittance-style balance stabilizer.

From the feet force/torque sensors it computes the measured centre of pressure (CoP),
compares it with a reference CoP (kept fixed, as in the CartesI/O paper: the ground
projection of the CoM when the stabilizer is switched on) and shifts the CoM reference
horizontally by δ::

    e = p_measured − p_reference
    ṁ = (e − m) / T                      washout: m follows the steady part of e
    δ̇ = K (e − m) − δ / τ,    |δ| <= δ_max

A push moves the CoP towards the support edge; moving the CoM *with* it (the robot yields)
accelerates the CoM so that the CoP comes back — the table-cart relation
``p = c − (z/g) c̈`` — and the leak ``τ`` returns the CoM to its nominal reference.

The washout ``T`` is what keeps the stabilizer safe at rest. Without it, a steady CoP error
(servo sag, a box carried in front of the body) is a positive feedback: a CoM moved forward
moves the CoP forward, so the CoM shift settles at ``Kτ / (1 − Kτ)`` times the initial
error — more on a compliant robot, whose CoM moves further than commanded, and unbounded
once that product reaches 1 — until the robot leans onto a foot edge and falls (G1 in
MuJoCo did within 3 s of standing still). Steady errors leave through the washout;
pushes, faster than ``T``, get the compliant response.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.backends.base import RobotState
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.base import CartesianInterface
from cartesio_cli.tasks.com import ComTask


@dataclass(frozen=True)
class FootSensor:
    """A foot's force/torque sensor: the link it sits on and the sole below it."""

    link: str
    force: str
    torque: str
    sole_depth: float  # distance from the sensor origin down to the sole plane (link z)


def center_of_pressure(
    wrenches: Sequence[tuple[pin.SE3, np.ndarray, np.ndarray, float]], min_force: float = 5.0
) -> tuple[np.ndarray, float] | None:
    """CoP (world xy) and total normal force from per-foot sensor readings.

    Each entry is ``(sensor pose in world, force, torque, sole depth)`` with the wrench the
    sensor measures in its own frame: MuJoCo's convention, the wrench the leg exerts on the
    foot — so the ground's wrench on the foot is its opposite. Feet carrying less than
    ``min_force`` newtons are ignored; ``None`` when no foot is loaded.
    """
    weighted = np.zeros(2)
    total = 0.0
    for pose, force, torque, depth in wrenches:
        f, tau = -np.asarray(force), -np.asarray(torque)  # the ground on the foot
        if f[2] < min_force:
            continue
        # Point p = (x, y, -depth) in the sensor frame with tau = p x f (free torque aside).
        px = (-tau[1] - depth * f[0]) / f[2]
        py = (tau[0] - depth * f[1]) / f[2]
        world = pose.act(np.array([px, py, -depth]))
        normal = float((pose.rotation @ f)[2])
        weighted += normal * world[:2]
        total += normal
    if total <= 0:
        return None
    return weighted / total, total


class Stabilizer:
    """Shifts the Com task's reference from the measured CoP (see the module docstring)."""

    def __init__(
        self,
        ci: CartesianInterface,
        feet: Sequence[FootSensor],
        com_task: str = "Com",
        name: str = "stabilizer",
        gain: float = 2.0,
        leak: float = 0.2,
        max_offset: float = 0.04,
        washout: float = 1.0,
        filter_time: float = 0.005,
        min_force: float = 5.0,
        enabled: bool = True,
    ) -> None:
        task = ci.get_task(com_task).task
        if not isinstance(task, ComTask):
            raise CartesioError(f"the stabilizer needs a Com task, '{com_task}' is {task.kind}")
        positive = (gain, "gain"), (leak, "leak"), (washout, "washout"), (max_offset, "max_offset")
        for value, label in positive:
            if not (np.isfinite(value) and value > 0):
                raise CartesioError(f"stabilizer: {label} must be a positive number, got {value}")
        for foot in feet:
            ci.robot.frame_id(foot.link)  # raises with close matches for unknown links
        self.name = name
        self.com = task
        self.feet = list(feet)
        self.gain, self.leak, self.max_offset = gain, leak, max_offset
        self.washout = washout
        self.filter_time, self.min_force = filter_time, min_force
        self.enabled = enabled
        self.cop_reference: np.ndarray | None = None
        self.cop: np.ndarray | None = None
        self.steady_error = np.zeros(2)  # m, the washed-out part of the CoP error
        self.offset = np.zeros(2)  # δ, the Com reference shift

    @classmethod
    def from_options(cls, ci: CartesianInterface, **options: Any) -> Stabilizer:
        """From YAML: ``feet: [{link, sole_depth, force?, torque?}], gain, leak, ...``."""
        feet = [
            FootSensor(
                link=f["link"],
                force=f.get("force", f"{f['link']}_force"),
                torque=f.get("torque", f"{f['link']}_torque"),
                sole_depth=float(f.get("sole_depth", 0.0)),
            )
            for f in options.pop("feet", [])
        ]
        if not feet:
            raise CartesioError("stabilizer: list the feet (link, sole_depth) under 'feet'")
        return cls(ci, feet, **options)

    def set_enabled(self, enabled: bool) -> None:
        """On: a new reference CoP is taken; off: the CoM offset fades out with the leak."""
        if enabled and not self.enabled:
            self.cop_reference = None
        self.enabled = bool(enabled)

    def measure(self, state: RobotState, robot: Any) -> tuple[np.ndarray, float] | None:
        """The CoP from the state's sensors (sensor frames from the model's kinematics)."""
        readings = []
        for foot in self.feet:
            if foot.force not in state.sensors or foot.torque not in state.sensors:
                raise CartesioError(
                    f"stabilizer: no sensor '{foot.force}'/'{foot.torque}' on this backend "
                    "(the MuJoCo backend makes them from the robot file's foot_sensors)"
                )
            readings.append(
                (
                    robot.frame_pose(foot.link),
                    state.sensors[foot.force],
                    state.sensors[foot.torque],
                    foot.sole_depth,
                )
            )
        return center_of_pressure(readings, self.min_force)

    def update(self, ci: CartesianInterface, state: RobotState, dt: float) -> None:
        """One admittance step; writes the Com task's reference offset."""
        measured = self.measure(state, ci.robot) if state.sensors else None
        if measured is not None:
            alpha = dt / (self.filter_time + dt)
            cop = measured[0]
            self.cop = cop if self.cop is None else self.cop + alpha * (cop - self.cop)
        error = np.zeros(2)
        if self.enabled and self.cop is not None:
            if self.cop_reference is None:
                # At rest the CoP is under the CoM: take the model's CoM, not a noisy sample.
                self.cop_reference = ci.robot.com()[:2].copy()
                # An error present at switch-on is steady already: no kick from it.
                self.steady_error = self.cop - self.cop_reference
            error = self.cop - self.cop_reference
            self.steady_error += dt * (error - self.steady_error) / self.washout
            error = error - self.steady_error
        offset = self.offset + dt * (self.gain * error - self.offset / self.leak)
        norm = float(np.linalg.norm(offset))
        if norm > self.max_offset:
            offset *= self.max_offset / norm
        self.offset = offset
        self.com.reference_offset[:2] = offset
