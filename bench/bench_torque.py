"""Per-tick cost of the torque (acceleration) controller on G1: cartesio vs TSID vs placo.

The problem is ``stacks/g1_torque.yaml``, read at run time (its gains, weights, friction,
sole rectangle): G1 standing on two 6-D surface contacts (``left_sole``/``right_sole``, each
a friction pyramid in the sole's axes and a centre-of-pressure rectangle, plus whatever rows
cartesio's contact model adds), the soles held (zero acceleration, damped), the centre of
mass (``K_p = lambda/dt²``, ``K_d = lambda2/dt`` or ``2√K_p``), the pelvis orientation, a
posture, the torques within the URDF efforts, joint position and velocity limits; dt = 1 ms.
The CoM target is ``--com-offset`` (2 cm forward by default) from where it stands.

Variants, timed in the same run:

* **cartesio HQP**: the stack file as shipped: the equations of motion, then the soles, then
  CoM + pelvis, then posture + the smallest wrenches (a strict hierarchy of 3 levels under
  the dynamics), built in-process as the tests build it (:class:`AccelerationController` on a
  :class:`RobotModel`, the kinematic state set by hand).
* **cartesio 1-level**: the peers' structure: the soles' level, then CoM, pelvis, posture
  (weight :data:`FLAT_POSTURE_WEIGHT`) and the wrenches in one weighted level (the stack
  dict of the file, rearranged). The baseline of the ratios and of the differences.
* **tsid** and **placo**: the 1-level problem in their own formulations, each in a worker
  process in its own venv (``bench/peers/``; neither can share our Pinocchio 4.1). A missing
  venv is skipped with the command that makes it (``bench/peers/setup.sh``).

One tick = kinematics + building the QP + solving + the joint torques, on one fixed state
(q, v): home after :data:`PREROLL_TICKS` ticks of cartesio's 1-level controller towards the
target (so v ≠ 0), the same for every library. Each library's torques, acceleration and
wrenches are compared with cartesio's, checked against the equations of motion of our own
Pinocchio model and against cartesio's own inequality rows and bounds.

Run:  .venv/bin/python bench/bench_torque.py [--ticks 2000] [--block 200] [--json out.json]
      [--com-offset 0.02 0 0] [--peers tsid placo] [--venvs bench/.venvs]
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table
from threadpoolctl import threadpool_limits

from cartesio_cli.controllers.acceleration import AccelerationController
from cartesio_cli.robot.config import RobotConfig
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.stack.loader import problem_from_dict
from cartesio_cli.tasks.com import ComTask
from cartesio_cli.yamlfile import load_yaml

ROOT = Path(__file__).resolve().parents[1]
STACK = ROOT / "stacks" / "g1_torque.yaml"
ROBOT = ROOT / "robots" / "g1.yaml"
PEERS = ROOT / "bench" / "peers"
VENVS = ROOT / "bench" / ".venvs"
SETUP = "bench/peers/setup.sh"
DT = 0.001
GRAVITY = 9.81
WARMUP_TICKS = 200
PREROLL_TICKS = 10  # ticks of cartesio's 1-level controller from home: the timed state
FLAT_POSTURE_WEIGHT = 1e-3  # the posture below CoM and pelvis, in one weighted level
FEET = ("LeftFoot", "RightFoot")
WEIGHTED = ("Com", "Waist", "Postural", "LeftForce", "RightForce")
BASELINE = "cartesio 1-level"
PEER_NAMES = ("tsid", "placo")
# The workers' thread pools (libtsid and Pinocchio are built with OpenMP, numpy with OpenBLAS)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
ACTIVE_TOLERANCE = 1e-4  # N or N·m: a row within this of its bound is active


# --------------------------------------------------------------------------- the problem


def shipped_stack() -> dict[str, Any]:
    """``stacks/g1_torque.yaml`` as a mapping, without its robot and controller keys."""
    data = dict(load_yaml(STACK.read_text(), STACK))
    data.pop("robot", None)
    data.pop("controller", None)
    return data


def one_level_stack(shipped: dict[str, Any]) -> dict[str, Any]:
    """The shipped stack with the peers' structure: the soles, then one weighted level."""
    data = copy.deepcopy(shipped)
    data["stack"] = [list(FEET), list(WEIGHTED)]
    data["Postural"] = {**data["Postural"], "weight": FLAT_POSTURE_WEIGHT}
    return data


def gains(task: dict[str, Any]) -> tuple[float, float]:
    """A task's K_p = lambda/dt² and K_d = lambda2/dt (2√K_p without lambda2)."""
    kp = float(task["lambda"]) / DT**2
    lambda2 = task.get("lambda2")
    return kp, float(lambda2) / DT if lambda2 is not None else 2.0 * math.sqrt(kp)


def new_robot() -> RobotModel:
    """G1 from its robot file, at home (on the ground)."""
    return RobotModel(RobotConfig.load(ROBOT))


def controller(stack: dict[str, Any], com_target: np.ndarray) -> AccelerationController:
    """cartesio's controller on its own G1 at home; references: home, the CoM target."""
    robot = new_robot()
    ctl = AccelerationController(robot, problem_from_dict(stack), DT)
    com = ctl.task("Com")
    assert isinstance(com, ComTask)
    com.reference = com_target.copy()
    return ctl


@dataclass
class State:
    """The timed state and the references (world), shared by every library."""

    q: np.ndarray
    v: np.ndarray
    com_target: np.ndarray
    home: RobotModel  # at home: the references are its poses


def make_state(com_offset: np.ndarray) -> State:
    """Home, then :data:`PREROLL_TICKS` ticks of cartesio's 1-level controller towards the
    CoM target on the kinematic model (the next velocity integrated, as the loop does)."""
    home = new_robot()
    target = home.com() + com_offset
    ctl = controller(one_level_stack(shipped_stack()), target)
    robot = ctl.robot
    q, v = robot.q_home.copy(), np.zeros(robot.nv)
    for _ in range(PREROLL_TICKS):
        robot.update(q, v)
        result = ctl.solve()
        if not result.ok:
            raise RuntimeError(f"pre-roll: cartesio's solve {result.status}: {result.message}")
        v = result.x.copy()
        q = robot.integrate(q, v, DT)
    return State(q, v, target, home)


def peer_urdf(config: RobotConfig, folder: Path) -> Path:
    """The robot's URDF without meshes (visual and collision elements dropped) and with the
    robot file's extra ``frames`` as fixed massless links: what the peers load."""
    if config.exclude_joints:
        raise RuntimeError("the peers' URDF has every joint: no exclude_joints expected")
    tree = ET.parse(config.urdf)
    root = tree.getroot()
    for link in root.iter("link"):
        for element in [e for e in link if e.tag in ("visual", "collision")]:
            link.remove(element)
    for name, frame in config.frames.items():
        ET.SubElement(root, "link", name=name)
        joint = ET.SubElement(root, "joint", name=f"{name}_fixed", type="fixed")
        ET.SubElement(joint, "parent", link=frame.parent)
        ET.SubElement(joint, "child", link=name)
        xyz, rpy = " ".join(map(str, frame.xyz)), " ".join(map(str, frame.rpy))
        ET.SubElement(joint, "origin", xyz=xyz, rpy=rpy)
    path = folder / f"{config.name}_peer.urdf"
    tree.write(path)
    check = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    robot = RobotModel(config)
    mass = sum(i.mass for i in robot.model.inertias)
    if list(check.names) != list(robot.model.names) or not math.isclose(
        sum(i.mass for i in check.inertias), mass, rel_tol=1e-12
    ):
        raise RuntimeError("the peers' URDF is not the same robot as cartesio's model")
    return path


def problem_message(state: State, urdf: Path, stack: dict[str, Any]) -> dict[str, Any]:
    """The problem as the workers read it (``bench/peers/worker_common.py``)."""
    home = state.home
    contacts = []
    feet = {stack[f]["distal_link"]: stack[f] for f in FEET}
    cones = {c["link"]: c for c in stack.values() if _is(c, "FrictionCone")}
    cops = {c["link"]: c for c in stack.values() if _is(c, "CoP")}
    eps = float(stack.get("solver_options", {}).get("regularization", 1e-6))
    forces = {c["link"]: c for c in stack.values() if _is(c, "Force")}
    weight = GRAVITY * sum(i.mass for i in home.model.inertias)
    for frame in stack["Dynamics"]["contacts"]:
        kp, kd = gains(feet[frame])
        if not cones[frame].get("local", False):
            raise RuntimeError("the peers take friction cones in the sole's axes (local: true)")
        contacts.append(
            {
                "frame": frame,
                "kp": kp,
                "kd": kd,
                "friction": float(cones[frame]["friction_coeff"]),
                "pyramid_slope": float(cones[frame]["friction_coeff"]) / math.sqrt(2.0),
                "x_limits": list(cops[frame]["x_limits"]),
                "y_limits": list(cops[frame]["y_limits"]),
                "reference": home.frame_pose(frame).homogeneous.tolist(),
                # the Force task's weight plus cartesio's regularisation ε, which its QPs
                # apply to the wrenches in units of the robot's weight m g
                "force_weight": float(forces[frame].get("weight", 1.0)) + eps / weight**2,
            }
        )
    com_kp, com_kd = gains(stack["Com"])
    ori_kp, ori_kd = gains(stack["Waist"])
    post_kp, post_kd = gains(stack["Postural"])
    limits = stack.get("JointLimits", {})
    return {
        "urdf": str(urdf),
        "dt": DT,
        "joint_names": home.joint_names,
        "q": state.q.tolist(),
        "v": state.v.tolist(),
        "effort": np.asarray(home.model.effortLimit)[6:].tolist(),
        "joint_limits": {
            "lower": home.q_lower[6:].tolist(),
            "upper": home.q_upper[6:].tolist(),
            "velocity": home.v_max[6:].tolist(),
            "braking_acceleration": float(limits.get("limits_acc", 1000.0)),
        },
        "contacts": contacts,
        "com": {
            "target": state.com_target.tolist(),
            "kp": com_kp,
            "kd": com_kd,
            "weight": float(stack["Com"].get("weight", 1.0)),
        },
        "orientation": {
            "frame": stack["Waist"]["distal_link"],
            "target": home.frame_pose(stack["Waist"]["distal_link"]).homogeneous.tolist(),
            "kp": ori_kp,
            "kd": ori_kd,
            "weight": float(stack["Waist"].get("weight", 1.0)),
        },
        "posture": {
            "target": home.q_home[7:].tolist(),
            "kp": post_kp,
            "kd": post_kd,
            "weight": float(stack["Postural"].get("weight", 1.0)),
        },
    }


def _is(entry: Any, kind: str) -> bool:
    """Whether a stack entry is an item of type ``kind``."""
    return isinstance(entry, dict) and entry.get("type") == kind


# --------------------------------------------------------------------------- runners


@dataclass
class Outputs:
    """One tick's solution: joint torques (29), acceleration (nv), world wrenches at the
    soles' origins (one row per contact), status."""

    tau: np.ndarray
    qdd: np.ndarray
    wrenches: np.ndarray
    status: str


class Runner(Protocol):
    """One library (variant) on the problem."""

    name: str
    info: dict[str, Any]

    def time_block(self, ticks: int) -> np.ndarray:
        """Durations (ns) of ``ticks`` ticks."""
        ...

    def outputs(self) -> Outputs:
        """One more tick and its solution."""
        ...

    def close(self) -> None:
        """Release what the runner holds."""
        ...


class CartesioRunner:
    """cartesio's controller in this process: ``robot.update(q, v)`` + ``solve()``."""

    def __init__(self, name: str, stack: dict[str, Any], state: State, levels: str) -> None:
        """The controller of ``stack`` at ``state``; ``levels`` describes its hierarchy."""
        self.name = name
        self.ctl = controller(stack, state.com_target)
        self.q, self.v = state.q.copy(), state.v.copy()
        self.info = {
            "library": "cartesio",
            "versions": {p: metadata.version(p) for p in ("pin", "daqp", "numpy", "scipy")},
            "solver": f"HierarchicalQp, back-end {self.ctl.solver.backend.name}",
            "levels": levels,
            "python": sys.executable,
        }

    def tick(self) -> None:
        """Kinematics, then the controller's solve (QP build, solve, torques)."""
        self.ctl.robot.update(self.q, self.v)
        self.ctl.solve()

    def time_block(self, ticks: int) -> np.ndarray:
        """Durations (ns) of ``ticks`` ticks, the cyclic GC paused."""
        out = np.empty(ticks, dtype=np.int64)
        clock = time.perf_counter_ns
        gc.collect()
        gc.disable()
        try:
            for i in range(ticks):
                t0 = clock()
                self.tick()
                out[i] = clock() - t0
        finally:
            gc.enable()
        return out

    def outputs(self) -> Outputs:
        """One more tick and its solution."""
        self.tick()
        ctl = self.ctl
        result = ctl.last_result
        status = result.status if result.ok else f"{result.status}: {result.message}"
        # per level: solved in closed form, or by the QP back-end (its status)
        short = ["cf" if s == "closed-form" else "qp" if s == "exitflag 1" else s
                 for s in result.level_status]  # fmt: skip
        status += f" ({' '.join(short)})"
        assert ctl.last_torque is not None
        return Outputs(
            ctl.last_torque[6:].copy(),
            ctl.last_acceleration.copy(),
            ctl.last_wrenches.copy(),
            status,
        )

    def close(self) -> None:
        """Nothing to release."""


class PeerError(RuntimeError):
    """A worker that could not be started or answered with an error."""


class PeerRunner:
    """A worker process in the peer's venv (protocol: ``bench/peers/worker_common.py``)."""

    def __init__(self, name: str, python: Path, problem: dict[str, Any], threads: int) -> None:
        """Start ``bench/peers/<name>_worker.py`` with ``python`` and send it ``problem``;
        its OpenMP / BLAS pools get ``threads`` threads. Raises :class:`PeerError`."""
        self.name = name
        drop = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")
        env = {k: v for k, v in os.environ.items() if k not in drop}
        env.update({variable: str(threads) for variable in THREAD_VARIABLES})
        self._stderr: IO[str] = tempfile.TemporaryFile("w+")  # noqa: SIM115 - closed by close()
        self.process = subprocess.Popen(
            [str(python), str(PEERS / f"{name}_worker.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            cwd=PEERS,
            env=env,
        )
        self.info = self._request(problem)
        self.info.pop("ready", None)

    def _request(self, message: dict[str, Any]) -> dict[str, Any]:
        """Send one message, read one reply (:class:`PeerError` if the worker is gone or
        answers with an error)."""
        process = self.process
        assert process.stdin is not None and process.stdout is not None
        try:
            process.stdin.write(json.dumps(message) + "\n")
            process.stdin.flush()
        except BrokenPipeError:
            raise PeerError(f"{self.name} worker exited: {self.stderr_tail()}") from None
        line = process.stdout.readline()
        if not line:
            raise PeerError(f"{self.name} worker exited: {self.stderr_tail()}")
        reply: dict[str, Any] = json.loads(line)
        if "error" in reply:
            raise PeerError(f"{self.name}: {reply['error']}")
        return reply

    def stderr_tail(self, lines: int = 6) -> str:
        """The last lines the worker wrote on stderr."""
        self._stderr.seek(0)
        text = [line.rstrip() for line in self._stderr if line.strip()]
        return " | ".join(text[-lines:]) or "(no output)"

    def time_block(self, ticks: int) -> np.ndarray:
        """Durations (ns) of ``ticks`` ticks, timed in the worker."""
        return np.asarray(self._request({"cmd": "time", "ticks": ticks})["ns"], dtype=np.int64)

    def outputs(self) -> Outputs:
        """One more tick in the worker and its solution."""
        reply = self._request({"cmd": "solve"})
        return Outputs(
            np.asarray(reply["tau"]),
            np.asarray(reply["qdd"]),
            np.asarray(reply["wrenches"]),
            reply["status"],
        )

    def close(self) -> None:
        """Ask the worker to exit; stop it (by its PID) if it does not."""
        process = self.process
        if process.poll() is None:
            try:
                assert process.stdin is not None
                process.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
                process.stdin.close()
                process.wait(timeout=10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                process.kill()
                process.wait()
        self._stderr.close()


def peer_python(venvs: Path, name: str) -> Path:
    """The interpreter of a peer's venv."""
    return venvs / name / "bin" / "python"


def start_peers(
    names: Sequence[str], venvs: Path, problem: dict[str, Any], threads: int, console: Console
) -> list[PeerRunner]:
    """A worker per peer whose venv exists; the others are skipped with how to make them."""
    runners = []
    for name in names:
        python = peer_python(venvs, name)
        if not python.exists():
            console.print(
                f"[yellow]{name}: skipped, no venv at {python.parent.parent} — create it with "
                f"`{SETUP}` (or pass --venvs DIR holding {name}/bin/python)"
            )
            continue
        try:
            runners.append(PeerRunner(name, python, problem, threads))
        except PeerError as exc:
            console.print(f"[yellow]{name}: skipped, the worker failed: {exc}")
    return runners


# --------------------------------------------------------------------------- measuring


@dataclass
class Timing:
    """Tick durations (µs) of one variant."""

    variant: str
    info: dict[str, Any]
    ticks: int
    min_us: float
    median_us: float
    p90_us: float
    p99_us: float
    slow: int  # ticks longer than 1 ms + 2 × the median (preempted, most likely)
    ratio: float = float("nan")  # median / the baseline's median
    ticks_us: list[float] = field(default_factory=list)  # every timed tick, in order


def interleaved(runners: Sequence[Runner], ticks: int, block: int) -> list[np.ndarray]:
    """Each runner's tick durations (µs): warm-up, then blocks of ``block`` ticks in turn,
    so that load from other processes falls on every runner alike."""
    for runner in runners:
        runner.time_block(WARMUP_TICKS)
    times: list[list[np.ndarray]] = [[] for _ in runners]
    for start in range(0, ticks, block):
        count = min(block, ticks - start)
        for runner, out in zip(runners, times, strict=True):
            out.append(runner.time_block(count))
    return [np.concatenate(t) / 1e3 for t in times]


def timings(runners: Sequence[Runner], ticks: int, block: int) -> list[Timing]:
    """Interleaved timing of every runner; ratios to :data:`BASELINE`."""
    rows = []
    for runner, t in zip(runners, interleaved(runners, ticks, block), strict=True):
        median = float(np.median(t))
        rows.append(
            Timing(
                runner.name,
                runner.info,
                len(t),
                float(t.min()),
                median,
                float(np.percentile(t, 90)),
                float(np.percentile(t, 99)),
                int(np.count_nonzero(t > 2 * median + 1000.0)),
                ticks_us=np.round(t, 1).tolist(),
            )
        )
    base = next((r.median_us for r in rows if r.variant == BASELINE), float("nan"))
    for row in rows:
        row.ratio = row.median_us / base
    return rows


# --------------------------------------------------------------------------- checking


@dataclass
class Check:
    """A solution checked against the problem and against the baseline's solution."""

    variant: str
    status: str
    fz: list[float]  # per contact [N]
    fz_sum: float
    newton_fz: float  # m (g + c̈_z) from the solution's q̈ [N]
    com_acc: list[float]  # c̈ [m/s²]
    pelvis_acc: float  # |ω̇| of the pelvis [rad/s²]
    tau_diff_norm: float  # ‖τ − τ_baseline‖ [N·m]
    tau_diff_max: float
    wrench_diff_max: float  # max |w − w_baseline| [N or N·m]
    eom_residual: float  # max |M q̈ + h − Σ Jᵀw − [0; τ]| [N or N·m]
    violation: float  # worst excess over cartesio's rows and bounds [N, N·m or rad/s²]
    active: dict[str, int]  # cartesio's rows at their bound, per kind (ROW_KINDS)
    tau: list[float] = field(default_factory=list)
    wrenches: list[list[float]] = field(default_factory=list)


@dataclass
class Rows:
    """cartesio's inequality rows and bounds of the 1-level problem at the timed state, on
    ``x = [q̈; w_1; w_2]`` (world wrenches at the soles' origins): ``lower <= C x <= upper``,
    ``lb <= x <= ub``; ``kinds`` names each row of ``C`` (cone, CoP, twist, torque)."""

    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    kinds: list[str]

    @property
    def per_sole(self) -> str:
        """``cone 5, CoP 4, twist 8``: the rows each sole has."""
        soles = max(1, self.kinds.count("cone") // 5)
        counts = {k: self.kinds.count(k) // soles for k in ("cone", "CoP", "twist", "other")}
        return ", ".join(f"{k} {n}" for k, n in counts.items() if n)


def cartesio_rows(ctl: AccelerationController) -> Rows:
    """The rows of ``ctl``'s last solve (its contact model's cones, CoPs, twists and torque
    limits; the joints' bounds on q̈), read from the controller itself so that they follow
    cartesio's code."""
    robot, contacts = ctl.robot, ctl.contacts
    assert contacts is not None
    mass = pin.crba(robot.model, robot.data, robot.q)
    bias = pin.nonLinearEffects(robot.model, robot.data, robot.q, robot.v)
    C, lower, upper = contacts.inequalities(mass, bias)
    # the order ContactModel.inequalities writes them in; "other" if it has changed
    kinds: list[str] = []
    for kind, items in (
        ("cone", contacts.cones),
        ("CoP", contacts.cops),
        ("twist", getattr(contacts, "twists", [])),
    ):
        for item in items:
            kinds += [kind] * int(item.ROWS)
    kinds += ["torque"] * (0 if contacts.torque is None else int(contacts.torque.rows.size))
    if len(kinds) != C.shape[0]:
        kinds = ["other"] * C.shape[0]
    free = np.full(contacts.size - robot.nv, np.inf)
    lb = np.r_[(ctl.lb - robot.v) / ctl.dt, -free]
    ub = np.r_[(ctl.ub - robot.v) / ctl.dt, free]
    return Rows(C, lower, upper, lb, ub, kinds)


ROW_KINDS = ("cone", "CoP", "twist", "torque", "bounds")


def check(
    name: str, out: Outputs, base: Outputs, state: State, stack: dict[str, Any], rows: Rows
) -> Check:
    """Evaluate a solution with our own Pinocchio model (cartesio's G1) and cartesio's rows."""
    robot = state.home
    model, data = robot.model, robot.model.createData()
    q, v, qdd = state.q, state.v, out.qdd
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    frames = [model.getFrameId(f) for f in stack["Dynamics"]["contacts"]]
    mass = float(sum(i.mass for i in model.inertias))
    # the equations of motion with the solution's wrenches
    generalized = np.asarray(pin.rnea(model, data, q, v, qdd)).copy()
    for frame, wrench in zip(frames, out.wrenches, strict=True):
        J = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        generalized -= J.T @ wrench
    generalized[6:] -= out.tau
    pin.centerOfMass(model, data, q, v, qdd)
    com_acc = np.asarray(data.acom[0]).copy()
    pelvis = model.getFrameId(stack["Waist"]["distal_link"])
    pin.forwardKinematics(model, data, q, v, qdd)
    pelvis_acc = pin.getFrameClassicalAcceleration(
        model, data, pelvis, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    ).angular
    # cartesio's rows at this solution: excess over each bound (<= 0 when satisfied)
    x = np.concatenate([qdd, out.wrenches.ravel()])
    gx = rows.C @ x
    excess = np.maximum(gx - rows.upper, rows.lower - gx)
    bound_excess = np.maximum(x - rows.ub, rows.lb - x)
    active = {k: 0 for k in ROW_KINDS}
    for kind, e in zip(rows.kinds, excess, strict=True):
        if e > -ACTIVE_TOLERANCE:
            active[kind] = active.get(kind, 0) + 1
    active["bounds"] = int(np.count_nonzero(bound_excess > -ACTIVE_TOLERANCE))
    tau_diff = out.tau - base.tau
    return Check(
        variant=name,
        status=out.status,
        fz=out.wrenches[:, 2].tolist(),
        fz_sum=float(out.wrenches[:, 2].sum()),
        newton_fz=mass * (GRAVITY + float(com_acc[2])),
        com_acc=com_acc.tolist(),
        pelvis_acc=float(np.linalg.norm(pelvis_acc)),
        tau_diff_norm=float(np.linalg.norm(tau_diff)),
        tau_diff_max=float(np.abs(tau_diff).max()),
        wrench_diff_max=float(np.abs(out.wrenches - base.wrenches).max()),
        eom_residual=float(np.abs(generalized).max()),
        violation=max(float(excess.max(initial=0.0)), float(bound_excess.max()), 0.0),
        active=active,
        tau=out.tau.tolist(),
        wrenches=out.wrenches.tolist(),
    )


# --------------------------------------------------------------------------- output


def describe(info: dict[str, Any]) -> str:
    """``tsid 1.10.0 (pin 4.0.0, ...)``: the library, its versions and its venv."""
    versions = dict(info.get("versions", {}))
    library = info.get("library", "?")
    own = versions.pop(library, "")
    rest = ", ".join(f"{k} {v}" for k, v in versions.items())
    where = info.get("prefix") or str(Path(info.get("python", "")).parent.parent)
    with contextlib.suppress(ValueError):  # outside the repository: the full path
        where = str(Path(where).relative_to(ROOT))
    return f"{library} {own} ({rest}); {where}".replace("  ", " ")


def print_timings(rows: list[Timing], console: Console, ticks: int, block: int) -> None:
    """The timing table."""
    table = Table(
        title=f"G1 torque-controller tick (kinematics + QP build + solve + torques), dt = "
        f"{DT * 1e3:g} ms; {ticks} ticks each, interleaved in blocks of {block}; slow: ticks "
        "over 2 × the median + 1 ms"
    )
    columns = ("variant", "median µs", "p90 µs", "p99 µs", "min µs", "slow", "× " + BASELINE)
    for column in columns:
        table.add_column(column, justify="left" if column == "variant" else "right")
    for r in rows:
        table.add_row(
            r.variant,
            f"{r.median_us:.0f}",
            f"{r.p90_us:.0f}",
            f"{r.p99_us:.0f}",
            f"{r.min_us:.0f}",
            str(r.slow),
            f"{r.ratio:.2f}",
        )
    console.print(table)
    for r in rows:
        extra = f"; QP {r.info['qp']}" if "qp" in r.info else ""
        levels = f"; {r.info['levels']}" if "levels" in r.info else ""
        console.print(
            f"  {r.variant}: {describe(r.info)}; {r.info.get('solver', '')}{levels}{extra}",
            highlight=False,
        )


def print_checks(
    checks: list[Check], desired: np.ndarray, rows: Rows, weight: float, console: Console
) -> None:
    """The solutions side by side: the same problem, the same answer?"""
    table = Table(
        title=f"Solutions at the timed state (m g = {weight:.1f} N; the CoM task asks c̈ = "
        f"K_p e − K_d ċ = [{desired[0]:.2f}, {desired[1]:.2f}, {desired[2]:.2f}] m/s²). Δ: "
        f"against {BASELINE}; EoM resid.: max |M q̈ + h − Σ Jᵀw − [0; τ]| in our model; "
        f"active rows ({'/'.join(ROW_KINDS)}) and violation: cartesio's rows (per sole: "
        f"{rows.per_sole}; the efforts; the joints' bounds on q̈) at their bound, worst excess"
    )
    columns = ("variant", "f_z L / R N", "Σf_z N", "m(g+c̈_z) N", "c̈ m/s²", "|ω̇| rad/s²",
               "‖Δτ‖ N·m", "max|Δτ|", "max|Δw|", "EoM resid.", "active rows", "violation",
               "status")  # fmt: skip
    for column in columns:
        table.add_column(column, justify="left" if column in ("variant", "status") else "right")
    for c in checks:
        table.add_row(
            c.variant,
            " / ".join(f"{f:.1f}" for f in c.fz),
            f"{c.fz_sum:.1f}",
            f"{c.newton_fz:.1f}",
            " ".join(f"{a:+.2f}" for a in c.com_acc),
            f"{c.pelvis_acc:.2f}",
            f"{c.tau_diff_norm:.3f}",
            f"{c.tau_diff_max:.3f}",
            f"{c.wrench_diff_max:.2f}",
            f"{c.eom_residual:.1e}",
            "/".join(str(c.active.get(k, 0)) for k in ROW_KINDS),
            f"{c.violation:.1e}",
            c.status,
        )
    console.print(table)


def desired_com_acceleration(state: State, stack: dict[str, Any]) -> np.ndarray:
    """``K_p (c* − c) − K_d ċ`` at the timed state (the drift J̇v left out)."""
    robot = state.home
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, state.q, state.v)
    kp, kd = gains(stack["Com"])
    return kp * (state.com_target - data.com[0]) - kd * data.vcom[0]


def metadata_of(args: argparse.Namespace, state: State) -> dict[str, Any]:
    """What the JSON report records about the run."""
    robot = state.home
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, state.q, state.v)
    return {
        "ticks": args.ticks,
        "block": args.block,
        "threads": args.threads,
        "warmup": WARMUP_TICKS,
        "preroll": PREROLL_TICKS,
        "dt": DT,
        "com_offset": list(args.com_offset),
        "com_error": (state.com_target - data.com[0]).tolist(),
        "v_norm": float(np.linalg.norm(state.v)),
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()),
    }


# --------------------------------------------------------------------------- main


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000, help="timed ticks per variant")
    parser.add_argument("--block", type=int, default=200, help="ticks per interleaved block")
    parser.add_argument("--json", type=Path, help="write the results to this file")
    parser.add_argument(
        "--com-offset",
        type=float,
        nargs=3,
        default=(0.02, 0.0, 0.0),
        metavar=("X", "Y", "Z"),
        help="CoM target from where it stands, world [m] (default 2 cm forward)",
    )
    parser.add_argument("--peers", nargs="*", default=list(PEER_NAMES), choices=PEER_NAMES)
    parser.add_argument(
        "--venvs", type=Path, default=VENVS, help="folder of the peers' venvs (<peer>/bin/python)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="OpenMP / BLAS threads of every library (default 1: a control loop's thread)",
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    """Build every variant, check their solutions, time them interleaved."""
    args = parse_args(argv)
    with threadpool_limits(args.threads):  # ours: OpenMP (Pinocchio) and OpenBLAS
        run(args, Console(width=200))


def run(args: argparse.Namespace, console: Console) -> None:
    """The benchmark proper (main's, within its thread limits)."""
    shipped = shipped_stack()
    flat = one_level_stack(shipped)
    state = make_state(np.asarray(args.com_offset, dtype=float))
    baseline = CartesioRunner(BASELINE, flat, state, "dynamics | feet | CoM, pelvis, "
                              f"posture (w {FLAT_POSTURE_WEIGHT:g}), wrenches")  # fmt: skip
    runners: list[Runner] = [
        CartesioRunner("cartesio HQP", shipped, state, "dynamics | feet | CoM, pelvis | "
                       "posture, wrenches (stacks/g1_torque.yaml)"),
        baseline,
    ]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        urdf = peer_urdf(state.home.config, Path(tmp))
        problem = problem_message(state, urdf, flat)
        runners += start_peers(args.peers, args.venvs, problem, args.threads, console)
        try:
            outputs = {r.name: r.outputs() for r in runners}
            rows = cartesio_rows(baseline.ctl)  # its last tick: the outputs' one
            base = outputs[BASELINE]
            checks = [check(n, o, base, state, flat, rows) for n, o in outputs.items()]
            weight = GRAVITY * sum(i.mass for i in state.home.model.inertias)
            desired = desired_com_acceleration(state, flat)
            print_checks(checks, desired, rows, weight, console)
            console.log(f"timing {len(runners)} variants x {args.ticks} ticks")
            timed = timings(runners, args.ticks, args.block)
        finally:
            for runner in runners:
                runner.close()
    print_timings(timed, console, args.ticks, args.block)
    if args.json:
        report = {
            "meta": metadata_of(args, state),
            "timings": [asdict(r) for r in timed],
            "solutions": [asdict(c) for c in checks],
        }
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
