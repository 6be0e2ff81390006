"""TSID on the torque benchmark's problem (``bench/bench_torque.py``); runs in bench/.venvs/tsid.

``InverseDynamicsFormulationAccForce`` (unknowns: q̈ and 12 point forces per contact, τ
eliminated) with:

* priority 0 (hard): the floating base's equations of motion, each contact's motion
  (``Contact6d``: the sole held, PD with the problem's gains), each contact's force
  inequalities (a friction pyramid at each of the four corners of the sole rectangle, total
  normal force in [0, 1e6] N: the rectangle's contact wrench cone, the yaw moment included),
  ``TaskActuationBounds`` (the efforts),
  ``TaskJointPosVelAccBounds`` (position, velocity limits; braking acceleration);
* priority 1 (weighted): ``TaskComEquality``, ``TaskSE3Equality`` on the pelvis masked to its
  orientation, ``TaskJointPosture``, each contact's force regularisation (weight vector
  ones: the squared norm of the 6-D wrench at the sole's origin).

Solver ``SolverHQuadProgFast`` (eiquadprog). One tick = ``computeProblemData`` + ``solve`` +
``getActuatorForces``. Protocol: :mod:`worker_common`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin  # before tsid: registers the converters tsid's wrappers use
import tsid
from worker_common import Tick, pose, serve, vector, versions


def corners(x_limits: list[float], y_limits: list[float]) -> np.ndarray:
    """The four corners (3 x 4, the contact frame's axes) of the sole rectangle."""
    (x0, x1), (y0, y1) = x_limits, y_limits
    return np.array([[x0, x0, x1, x1], [y0, y1, y0, y1], [0.0, 0.0, 0.0, 0.0]])


class TsidController:
    """The problem in TSID's formulation (module doc)."""

    def __init__(self, problem: dict[str, Any]) -> None:
        """Build the formulation of ``problem`` (the driver's message)."""
        self.robot = tsid.RobotWrapper(problem["urdf"], [], pin.JointModelFreeFlyer(), False)
        model = self.robot.model()
        self.model = model
        names = problem["joint_names"]
        model_names = [model.names[j] for j in range(2, model.njoints)]
        if model_names != names:
            raise RuntimeError(f"joint order differs from the driver's: {model_names[:3]}...")
        self.q = vector(problem["q"])
        self.v = vector(problem["v"])
        dt = float(problem["dt"])
        na = self.robot.na
        inv = tsid.InverseDynamicsFormulationAccForce("tsid", self.robot, False)
        inv.computeProblemData(0.0, self.q, self.v)
        self.inv = inv
        data = inv.data()
        self.contacts: list[tuple[str, Any, int]] = []
        for spec in problem["contacts"]:
            name = spec["frame"]
            contact = tsid.Contact6d(
                name,
                self.robot,
                spec["frame"],
                corners(spec["x_limits"], spec["y_limits"]),
                np.array([0.0, 0.0, 1.0]),
                float(spec["pyramid_slope"]),
                0.0,
                1e6,
            )
            contact.setKp(float(spec["kp"]) * np.ones(6))
            contact.setKd(float(spec["kd"]) * np.ones(6))
            contact.setRegularizationTaskWeightVector(np.ones(6))
            contact.setReference(pin.SE3(pose(spec["reference"])))
            inv.addRigidContact(contact, float(spec["force_weight"]), 1.0, 0)
            self.contacts.append((name, contact, model.getFrameId(spec["frame"])))

        com = problem["com"]
        self.com_task = tsid.TaskComEquality("com", self.robot)
        self.com_task.setKp(float(com["kp"]) * np.ones(3))
        self.com_task.setKd(float(com["kd"]) * np.ones(3))
        inv.addMotionTask(self.com_task, float(com["weight"]), 1, 0.0)
        sample = tsid.TrajectorySample(3)
        sample.pos(vector(com["target"]))
        sample.vel(np.zeros(3))
        sample.acc(np.zeros(3))
        self.com_task.setReference(sample)

        ori = problem["orientation"]
        self.ori_task = tsid.TaskSE3Equality("orientation", self.robot, ori["frame"])
        self.ori_task.setKp(float(ori["kp"]) * np.ones(6))
        self.ori_task.setKd(float(ori["kd"]) * np.ones(6))
        self.ori_task.setMask(np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]))
        inv.addMotionTask(self.ori_task, float(ori["weight"]), 1, 0.0)
        self.ori_traj = tsid.TrajectorySE3Constant("orientation", pin.SE3(pose(ori["target"])))
        self.ori_task.setReference(self.ori_traj.computeNext())

        posture = problem["posture"]
        self.posture_task = tsid.TaskJointPosture("posture", self.robot)
        self.posture_task.setKp(float(posture["kp"]) * np.ones(na))
        self.posture_task.setKd(float(posture["kd"]) * np.ones(na))
        inv.addMotionTask(self.posture_task, float(posture["weight"]), 1, 0.0)
        self.posture_traj = tsid.TrajectoryEuclidianConstant("posture", vector(posture["target"]))
        self.posture_task.setReference(self.posture_traj.computeNext())

        effort = vector(problem["effort"])
        self.actuation = tsid.TaskActuationBounds("torques", self.robot)
        self.actuation.setBounds(-effort, effort)
        inv.addActuationTask(self.actuation, 1.0, 0, 0.0)

        limits = problem["joint_limits"]
        self.bounds = tsid.TaskJointPosVelAccBounds("joint limits", self.robot, dt, False)
        self.bounds.setPositionBounds(vector(limits["lower"]), vector(limits["upper"]))
        self.bounds.setVelocityBounds(vector(limits["velocity"]))
        self.bounds.setAccelerationBounds(float(limits["braking_acceleration"]) * np.ones(na))
        inv.addMotionTask(self.bounds, 1.0, 0, 0.0)

        self.solver = tsid.SolverHQuadProgFast("quadprog")
        self.solver.resize(inv.nVar, inv.nEq, inv.nIn)
        self.sizes = {"variables": inv.nVar, "equalities": inv.nEq, "inequalities": inv.nIn}
        self.data = data
        self.solution: Any = None
        self.tau = np.zeros(na)

    def tick(self) -> None:
        """Build the HQP at the state, solve it, the torques."""
        hqp = self.inv.computeProblemData(0.0, self.q, self.v)
        self.solution = self.solver.solve(hqp)
        self.tau = self.inv.getActuatorForces(self.solution)

    def outputs(self) -> Tick:
        """The last tick's torques, acceleration and wrenches (at the sole, world axes)."""
        sol = self.solution
        wrenches = []
        for name, contact, frame in self.contacts:
            local = contact.getForceGeneratorMatrix @ self.inv.getContactForce(name, sol)
            rotation = self.robot.framePosition(self.data, frame).rotation
            wrenches.append(np.concatenate([rotation @ local[:3], rotation @ local[3:]]))
        status = "ok" if sol.status == 0 else f"status {sol.status}"
        return Tick(np.array(self.tau), np.array(self.inv.getAccelerations(sol)), wrenches, status)


def build(problem: dict[str, Any]) -> tuple[TsidController, dict[str, Any]]:
    """The controller and what the driver reports about it."""
    controller = TsidController(problem)
    info = {
        "library": "tsid",
        "versions": versions("tsid", "libtsid", "pin", "eiquadprog", "numpy"),
        "solver": "SolverHQuadProgFast (eiquadprog)",
        "qp": controller.sizes,
    }
    return controller, info


if __name__ == "__main__":
    serve(build)
