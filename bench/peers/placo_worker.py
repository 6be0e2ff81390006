"""placo on the torque benchmark's problem (``bench/bench_torque.py``); runs in bench/.venvs/placo.

``DynamicsSolver`` (unknowns: q̈ and a 6-D wrench per contact; τ is an expression of them)
with:

* hard: the floating base's equations of motion (placo's own), each sole's frame task
  (position and orientation, PD with the problem's gains) as the motion of its
  ``add_planar_contact`` (unilateral, friction pyramid ``|f_x|, |f_y| <= μ f_z`` in the
  sole's axes, ZMP within ``length x width``); torque, joint and velocity limits
  (``enable_*_limits``, braking acceleration ``set_qdd_safe``);
* soft (weighted): ``add_com_task``, ``add_orientation_task`` (pelvis), ``add_joints_task``
  (posture), each contact's ``weight_forces`` / ``weight_moments``.

placo's planar contact is centred on its frame, and the problem's sole rectangle is not
centred on the sole frame: the worker adds a frame at the rectangle's centre
(``<sole>_cop_centre``, a fixed massless link in a copy of the URDF) and puts the contact
there; its wrench is moved back to the sole's origin for the driver. The planar contact does
not bound the moment about the sole's normal (a sole carrying no weight may still twist),
and its ``weight_moments`` acts on the moment about the rectangle's centre. ``torque_cost``
is set to 0 (cartesio, TSID have no such term). One tick = set the state + ``update_kinematics`` +
``solve(False)``. Protocol: :mod:`worker_common`.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import placo
from worker_common import Tick, pose, serve, vector, versions

CENTRE = "{}_cop_centre"


def urdf_with_centres(urdf: str, contacts: list[dict[str, Any]], folder: Path) -> Path:
    """A copy of ``urdf`` with a frame at the centre of each contact's sole rectangle."""
    tree = ET.parse(urdf)
    root = tree.getroot()
    for spec in contacts:
        (x0, x1), (y0, y1) = spec["x_limits"], spec["y_limits"]
        name = CENTRE.format(spec["frame"])
        ET.SubElement(root, "link", name=name)
        joint = ET.SubElement(root, "joint", name=f"{name}_joint", type="fixed")
        ET.SubElement(joint, "parent", link=spec["frame"])
        ET.SubElement(joint, "child", link=name)
        ET.SubElement(joint, "origin", xyz=f"{(x0 + x1) / 2} {(y0 + y1) / 2} 0", rpy="0 0 0")
    path = folder / "placo_robot.urdf"
    tree.write(path)
    return path


class PlacoController:
    """The problem in placo's dynamics solver (module doc)."""

    def __init__(self, problem: dict[str, Any]) -> None:
        """Build the solver of ``problem`` (the driver's message)."""
        self._folder = tempfile.TemporaryDirectory()
        urdf = urdf_with_centres(problem["urdf"], problem["contacts"], Path(self._folder.name))
        robot = placo.RobotWrapper(str(urdf), placo.Flags.ignore_collisions)
        self.robot = robot
        names = list(problem["joint_names"])
        offsets = [robot.get_joint_v_offset(n) for n in names]
        if offsets != list(range(6, 6 + len(names))):
            raise RuntimeError("placo's joint order differs from the driver's")
        self.joint_v = np.array(offsets)
        self.q = vector(problem["q"])
        self.v = vector(problem["v"])
        if self.q.size != robot.model.nq or self.v.size != robot.model.nv:
            raise RuntimeError("placo's model has another size than the driver's")
        self._set_state()

        solver = placo.DynamicsSolver(robot)
        solver.dt = float(problem["dt"])
        solver.torque_cost = 0.0
        self.contacts: list[tuple[Any, str, np.ndarray]] = []
        for spec in problem["contacts"]:
            (x0, x1), (y0, y1) = spec["x_limits"], spec["y_limits"]
            centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
            reference = pose(spec["reference"])
            reference[:3, 3] += reference[:3, :3] @ centre
            frame = CENTRE.format(spec["frame"])
            task = solver.add_frame_task(frame, reference)
            task.configure(frame, "hard", 1.0, 1.0)
            for part in (task.position(), task.orientation()):
                part.kp = float(spec["kp"])
                part.kd = float(spec["kd"])
            contact = solver.add_planar_contact(task)
            contact.length = x1 - x0
            contact.width = y1 - y0
            contact.mu = float(spec["pyramid_slope"])
            contact.weight_forces = float(spec["force_weight"])
            contact.weight_moments = float(spec["force_weight"])
            self.contacts.append((contact, frame, centre))

        com = problem["com"]
        self.com_task = solver.add_com_task(vector(com["target"]))
        self.com_task.configure("com", "soft", float(com["weight"]))
        self.com_task.kp, self.com_task.kd = float(com["kp"]), float(com["kd"])

        ori = problem["orientation"]
        target = pose(ori["target"])[:3, :3]
        self.ori_task = solver.add_orientation_task(ori["frame"], target)
        self.ori_task.configure("orientation", "soft", float(ori["weight"]))
        self.ori_task.kp, self.ori_task.kd = float(ori["kp"]), float(ori["kd"])

        posture = problem["posture"]
        self.posture_task = solver.add_joints_task()
        self.posture_task.set_joints(dict(zip(names, posture["target"], strict=True)))
        self.posture_task.configure("posture", "soft", float(posture["weight"]))
        self.posture_task.kp, self.posture_task.kd = float(posture["kp"]), float(posture["kd"])

        limits = problem["joint_limits"]
        effort = vector(problem["effort"])
        model = robot.model
        urdf_effort = np.asarray(model.effortLimit)[self.joint_v]
        urdf_velocity = np.asarray(model.velocityLimit)[self.joint_v]
        if not (
            np.allclose(urdf_effort, effort)
            and np.allclose(urdf_velocity, vector(limits["velocity"]))
        ):
            raise RuntimeError("placo reads other effort or velocity limits from the URDF")
        for name in names:
            solver.set_qdd_safe(name, float(limits["braking_acceleration"]))
        solver.enable_torque_limits(True)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(True)
        self.solver = solver
        self.result: Any = None

    def _set_state(self) -> None:
        """The problem's q and v into placo's robot state."""
        self.robot.state.q = self.q
        self.robot.state.qd = self.v

    def tick(self) -> None:
        """Set the state, the kinematics, solve (no integration)."""
        self._set_state()
        self.robot.update_kinematics()
        self.result = self.solver.solve(False)

    def outputs(self) -> Tick:
        """The last tick's torques, acceleration and wrenches (at the sole, world axes)."""
        result = self.result
        wrenches = []
        for contact, frame, centre in self.contacts:
            local = np.asarray(contact.wrench, dtype=float).reshape(6)
            moment = local[3:] + np.cross(centre, local[:3])  # at the sole's origin
            rotation = self.robot.get_T_world_frame(frame)[:3, :3]
            wrenches.append(np.concatenate([rotation @ local[:3], rotation @ moment]))
        tau = np.asarray(result.tau)[self.joint_v]
        status = "ok" if result.success else "failed"
        return Tick(tau, np.array(result.qdd), wrenches, status)


def build(problem: dict[str, Any]) -> tuple[PlacoController, dict[str, Any]]:
    """The controller and what the driver reports about it."""
    controller = PlacoController(problem)
    info = {
        "library": "placo",
        "versions": versions("placo", "pin", "numpy"),
        "solver": "DynamicsSolver (eiquadprog, equalities eliminated by QR)",
    }
    return controller, info


if __name__ == "__main__":
    serve(build)
