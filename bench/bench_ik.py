"""Per-tick cost of velocity IK: cartesio (single level / strict hierarchy) vs pink vs mink.

Three problems, solved by every library with the same tasks, gains, weights, limits, damping
and period (dt = 1 ms); the targets are steps applied at tick 0:

* ``panda``:    tool pose 10 cm away + posture;
* ``centauro``: both hands 15 cm lower and 5 cm inwards, four wheels held (6-D, world),
  pelvis orientation, posture;
* ``g1``:       CoM 5 cm lower, both hands 15 cm forward and up (position), feet held
  (6-D), posture.

One tick = kinematics + building the QP + solving + integrating the configuration. The
libraries share one convention, so the gains map one to one: cartesio solves
``min Σ w‖J v − (λ/dt) e‖² + ε‖v‖²``; pink and mink solve ``min Σ ‖c (J Δq + α e)‖² + ε‖Δq‖²``
with ``Δq = v dt`` and their error sign; the same problem with ``α = λ`` and ``c = √w``.
Joint limits use pink's default gain (0.5) everywhere and velocity limits the URDF values.

Run:  .venv/bin/python bench/bench_ik.py [--ticks 2000] [--json out.json] [--profile] [--stacks]
      [--collision] [--problems ...]

``--stacks`` adds the compute time of every shipped stack's 1 kHz control tick (median, p99);
``--collision`` the cost of CENTAURO's collision constraint with 10 and 50 active pairs, against
mink's CollisionAvoidanceLimit on the same scene (``--problems`` with no name: only that).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import functools
import gc
import io
import json
import os
import platform
import pstats
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import mink
import mujoco
import numpy as np
import pink
import pinocchio as pin
from rich.console import Console
from rich.table import Table

from cartesio_cli.backends.mujoco_home import FREE_JOINT_NAME, joint_address_map
from cartesio_cli.backends.mujoco_options import MujocoOptions
from cartesio_cli.backends.mujoco_scene import build_scene
from cartesio_cli.controllers.ik import IkController
from cartesio_cli.robot.config import RobotConfig
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.stack.loader import problem_from_dict
from cartesio_cli.tasks.cartesian import CartesianTask
from cartesio_cli.tasks.com import ComTask

ROOT = Path(__file__).resolve().parents[1]
DT = 0.001
DAMPING = 1e-6  # cartesio's regularization ε; pink/mink's Tikhonov damping
JOINT_LIMIT_GAIN = 0.5  # pink's default ConfigurationLimit gain, used by all libraries
WARMUP_TICKS = 100
POSITION_ROWS, ORIENTATION_ROWS = [0, 1, 2], [3, 4, 5]


# --------------------------------------------------------------------------- problems


@dataclass(frozen=True)
class TaskDef:
    """One task, identical for every library.

    ``rows`` is ``pose``, ``position`` or ``orientation`` (frame tasks); ``level`` is the
    priority in the strict hierarchy; ``offset`` moves the target (world frame) at tick 0.
    """

    label: str
    kind: str  # frame | com | posture
    lam: float
    weight: float
    level: int
    group: str
    frame: str = ""
    rows: str = "pose"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ProblemDef:
    """A named problem on a robot file."""

    name: str
    robot: str
    tasks: tuple[TaskDef, ...]


def _posture(level: int) -> TaskDef:
    return TaskDef("Postural", "posture", lam=0.01, weight=1e-3, level=level, group="posture")


def _held(label: str, frame: str, group: str) -> TaskDef:
    return TaskDef(label, "frame", lam=0.1, weight=10.0, level=0, group=group, frame=frame)


def _panda() -> ProblemDef:
    ee = TaskDef(
        "EndEffector", "frame", 0.05, 1.0, 0, "tool", "panda_hand_tcp", offset=(0.06, 0.0, -0.08)
    )
    return ProblemDef("panda", "robots/panda.yaml", (ee, _posture(1)))


def _centauro() -> ProblemDef:
    wheels = tuple(_held(f"Wheel{i}", f"contact_{i}", "wheels") for i in range(1, 5))
    hands = (
        TaskDef("LeftArm", "frame", 0.05, 1.0, 1, "hands", "arm1_8", offset=(0.0, -0.05, -0.15)),
        TaskDef("RightArm", "frame", 0.05, 1.0, 1, "hands", "arm2_8", offset=(0.0, 0.05, -0.15)),
    )
    pelvis = TaskDef("Pelvis", "frame", 0.05, 0.5, 1, "pelvis", "pelvis", rows="orientation")
    return ProblemDef("centauro", "robots/centauro.yaml", wheels + hands + (pelvis, _posture(2)))


def _g1() -> ProblemDef:
    feet = (
        _held("LeftFoot", "left_ankle_roll_link", "feet"),
        _held("RightFoot", "right_ankle_roll_link", "feet"),
    )
    up = (0.15, 0.0, 0.15)
    hands = tuple(
        TaskDef(
            f"{s.title()}Hand", "frame", 0.05, 1.0, 1, "hands", f"{s}_rubber_hand", "position", up
        )
        for s in ("left", "right")
    )
    com = TaskDef("Com", "com", 0.05, 1.0, 1, "com", offset=(0.0, 0.0, -0.05))
    return ProblemDef("g1", "robots/g1.yaml", feet + (com,) + hands + (_posture(2),))


PROBLEMS: dict[str, Callable[[], ProblemDef]] = {"panda": _panda, "centauro": _centauro, "g1": _g1}


@dataclass
class Setup:
    """A problem bound to its robot: the pinocchio model, home and world targets."""

    problem: ProblemDef
    config: RobotConfig
    robot: RobotModel  # used to evaluate the errors of every library
    q_home: np.ndarray
    targets: dict[str, pin.SE3 | np.ndarray]


def make_setup(problem: ProblemDef) -> Setup:
    config = RobotConfig.load(ROOT / problem.robot)
    robot = RobotModel(config)
    q_home = robot.q_home.copy()
    robot.update(q_home)
    targets: dict[str, pin.SE3 | np.ndarray] = {}
    for task in problem.tasks:
        offset = np.array(task.offset)
        if task.kind == "frame":
            pose = robot.frame_pose(task.frame)
            targets[task.label] = pin.SE3(pose.rotation, pose.translation + offset)
        elif task.kind == "com":
            targets[task.label] = robot.com() + offset
        else:
            targets[task.label] = q_home.copy()
    return Setup(problem, config, robot, q_home, targets)


# --------------------------------------------------------------------------- runners


class Runner(Protocol):
    """One library on one problem: ``tick`` is what is timed."""

    def reset(self) -> None: ...

    def tick(self) -> None: ...

    def after_tick(self) -> None: ...

    def q_pinocchio(self) -> np.ndarray: ...

    def qp_fraction(self) -> float: ...


def _cartesio_task(task: TaskDef) -> dict[str, Any]:
    entry: dict[str, Any] = {"lambda": task.lam, "weight": task.weight}
    if task.kind == "posture":
        return {"type": "Postural", **entry}
    if task.kind == "com":
        return {"type": "Com", **entry}
    entry |= {"type": "Cartesian", "distal_link": task.frame}
    if task.rows != "pose":
        entry["indices"] = POSITION_ROWS if task.rows == "position" else ORIENTATION_ROWS
    return entry


def cartesio_stack(problem: ProblemDef, back_end: str, single_level: bool) -> dict[str, Any]:
    """The stack mapping (as a YAML file would give it) of a problem."""
    if single_level:
        stack = [[t.label for t in problem.tasks]]
    else:
        levels = sorted({t.level for t in problem.tasks})
        stack = [[t.label for t in problem.tasks if t.level == lv] for lv in levels]
    data: dict[str, Any] = {
        "stack": stack,
        "constraints": ["JointLimits", "VelocityLimits"],
        "solver_options": {"back_end": back_end, "regularization": DAMPING},
        "JointLimits": {"type": "JointLimits", "bound_scaling": JOINT_LIMIT_GAIN},
        "VelocityLimits": {"type": "VelocityLimits", "bound_scaling": 1.0},
    }
    for task in problem.tasks:
        data[task.label] = _cartesio_task(task)
    return data


class CartesioRunner:
    """cartesio's IkController on its own RobotModel."""

    def __init__(self, setup: Setup, back_end: str, single_level: bool, always_qp: bool) -> None:
        self.setup = setup
        self.robot = RobotModel(setup.config)
        problem = problem_from_dict(cartesio_stack(setup.problem, back_end, single_level))
        self.controller = IkController(self.robot, problem, DT)
        self.controller.solver.always_qp = always_qp
        for label, target in setup.targets.items():
            task = self.controller.task(label)
            if isinstance(task, CartesianTask | ComTask):
                task.reference = target.copy()
        self.q = setup.q_home.copy()
        self._qp_ticks = 0
        self._ticks = 0

    def reset(self) -> None:
        self.q = self.setup.q_home.copy()
        self._qp_ticks = self._ticks = 0

    def tick(self) -> None:
        self.robot.update(self.q)
        v = self.controller.solve().x
        self.q = self.robot.integrate(self.q, v, DT)

    def after_tick(self) -> None:
        statuses = self.controller.last_result.level_status
        self._ticks += 1
        self._qp_ticks += any(s != "closed-form" for s in statuses)

    def q_pinocchio(self) -> np.ndarray:
        return self.q

    def qp_fraction(self) -> float:
        return self._qp_ticks / max(self._ticks, 1)


def _pink_task(task: TaskDef, target: pin.SE3 | np.ndarray) -> pink.tasks.Task:
    cost = float(np.sqrt(task.weight))
    if task.kind == "posture":
        posture = pink.tasks.PostureTask(cost=cost, gain=task.lam)
        posture.set_target(target)
        return posture
    if task.kind == "com":
        com = pink.tasks.ComTask(cost=cost, gain=task.lam)
        com.set_target(target)
        return com
    p_cost = cost if task.rows in ("pose", "position") else 0.0
    o_cost = cost if task.rows in ("pose", "orientation") else 0.0
    frame = pink.tasks.FrameTask(task.frame, p_cost, o_cost, gain=task.lam)
    frame.set_target(target)
    return frame


class PinkRunner:
    """pink.solve_ik on the same pinocchio model as cartesio, pink's default limits."""

    def __init__(self, setup: Setup, solver: str) -> None:
        self.setup = setup
        self.solver = solver
        self.model = setup.robot.model
        self.configuration = pink.Configuration(self.model, self.model.createData(), setup.q_home)
        self.tasks = [_pink_task(t, setup.targets[t.label]) for t in setup.problem.tasks]
        self.limits = [
            pink.limits.ConfigurationLimit(self.model, config_limit_gain=JOINT_LIMIT_GAIN),
            pink.limits.VelocityLimit(self.model),
        ]

    def reset(self) -> None:
        self.configuration.update(self.setup.q_home.copy())

    def tick(self) -> None:
        conf = self.configuration
        v = pink.solve_ik(
            conf, self.tasks, DT, solver=self.solver, damping=DAMPING, limits=self.limits
        )
        conf.update(pin.integrate(self.model, conf.q, v * DT))

    def after_tick(self) -> None:
        pass

    def q_pinocchio(self) -> np.ndarray:
        return np.array(self.configuration.q)

    def qp_fraction(self) -> float:
        return 1.0


class QposMap:
    """Configuration conversion between the pinocchio and the MuJoCo model (by joint name)."""

    def __init__(self, robot: RobotModel, model: mujoco.MjModel) -> None:
        addresses = joint_address_map(model)
        self.floating = robot.floating_base
        self.free_adr = addresses[FREE_JOINT_NAME][0] if self.floating else -1
        first = 2 if self.floating else 1
        pairs = [
            (robot.model.joints[j].idx_q, addresses[robot.model.names[j]][0])
            for j in range(first, robot.model.njoints)
        ]
        self.pin_idx = np.array([p for p, _ in pairs])
        self.mj_idx = np.array([m for _, m in pairs])
        self.nq_pin, self.nq_mj = robot.nq, model.nq

    def to_mujoco(self, q: np.ndarray, qpos0: np.ndarray) -> np.ndarray:
        qpos = qpos0.copy()
        qpos[self.mj_idx] = q[self.pin_idx]
        if self.floating:
            a = self.free_adr
            qpos[a : a + 3] = q[:3]
            qpos[a + 3], qpos[a + 4 : a + 7] = q[6], q[3:6]  # xyzw -> wxyz
        return qpos

    def to_pinocchio(self, qpos: np.ndarray, q0: np.ndarray) -> np.ndarray:
        q = q0.copy()
        q[self.pin_idx] = qpos[self.mj_idx]
        if self.floating:
            a = self.free_adr
            q[:3], q[3:6], q[6] = qpos[a : a + 3], qpos[a + 4 : a + 7], qpos[a + 3]
        return q


def _kinematic_urdf(config: RobotConfig, tmp: Path) -> Path:
    """The robot's URDF with the joints cartesio excludes turned fixed (same joint set)."""
    if not config.exclude_joints:
        return config.urdf
    tree = ET.parse(config.urdf)
    for mesh in tree.getroot().iter("mesh"):
        if "filename" in mesh.attrib:
            mesh.set("filename", str(resolve_uri(mesh.attrib["filename"], config.urdf.parent)))
    for joint in tree.getroot().iter("joint"):
        if joint.get("name") in config.exclude_joints:
            joint.set("type", "fixed")
            for child in [c for c in joint if c.tag in ("axis", "limit", "mimic", "dynamics")]:
                joint.remove(child)
    path = tmp / f"{config.name}_kinematic.urdf"
    tree.write(path)
    return path


def mujoco_model(setup: Setup) -> mujoco.MjModel:
    """build_scene on the same URDF (wheels unlimited like cartesio's continuous joints)."""
    config = setup.config
    options = MujocoOptions.from_dict(
        {"collision": "none", "wheel_joints": config.mujoco.get("wheel_joints", [])}
    )
    with tempfile.TemporaryDirectory() as tmp:
        urdf = _kinematic_urdf(config, Path(tmp))
        model = build_scene(urdf, config.floating_base, {}, options)
    hinge = [j for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
    assert len(hinge) == len(setup.robot.joint_names), "MuJoCo and pinocchio joint sets differ"
    return model


def _mink_task(task: TaskDef, target: pin.SE3 | np.ndarray, model: mujoco.MjModel) -> Any:
    cost = float(np.sqrt(task.weight))
    if task.kind == "posture":
        posture = mink.PostureTask(model, cost=cost, gain=task.lam)
        posture.set_target(target)
        return posture
    if task.kind == "com":
        com = mink.ComTask(cost=cost, gain=task.lam)
        com.set_target(target)
        return com
    p_cost = cost if task.rows in ("pose", "position") else 0.0
    o_cost = cost if task.rows in ("pose", "orientation") else 0.0
    frame = mink.FrameTask(task.frame, "body", p_cost, o_cost, gain=task.lam)
    assert isinstance(target, pin.SE3)
    frame.set_target(mink.SE3.from_matrix(target.homogeneous))
    return frame


class MinkRunner:
    """mink.solve_ik on the MjModel of build_scene; configuration and velocity limits."""

    def __init__(self, setup: Setup, solver: str) -> None:
        self.setup = setup
        self.solver = solver
        model = mujoco_model(setup)
        self.map = QposMap(setup.robot, model)
        self.qpos_home = self.map.to_mujoco(setup.q_home, model.qpos0)
        self.configuration = mink.Configuration(model, self.qpos_home)
        targets = dict(setup.targets)
        targets["Postural"] = self.qpos_home
        self.tasks = [_mink_task(t, targets[t.label], model) for t in setup.problem.tasks]
        v_max = setup.robot.v_max
        velocities = {n: float(v_max[setup.robot.dof_index(n)]) for n in setup.robot.joint_names}
        self.limits = [
            mink.ConfigurationLimit(model, gain=JOINT_LIMIT_GAIN),
            mink.VelocityLimit(model, velocities),
        ]

    def reset(self) -> None:
        self.configuration.update(self.qpos_home.copy())

    def tick(self) -> None:
        conf = self.configuration
        v = mink.solve_ik(conf, self.tasks, DT, self.solver, damping=DAMPING, limits=self.limits)
        conf.integrate_inplace(v, DT)

    def after_tick(self) -> None:
        pass

    def q_pinocchio(self) -> np.ndarray:
        return self.map.to_pinocchio(self.configuration.q, self.setup.q_home)

    def qp_fraction(self) -> float:
        return 1.0


@dataclass(frozen=True)
class Variant:
    """A library configuration to benchmark."""

    name: str
    make: Callable[[Setup], Runner]


VARIANTS: tuple[Variant, ...] = (
    Variant("cartesio 1-level piqp", lambda s: CartesioRunner(s, "piqp", True, False)),
    Variant("cartesio 1-level daqp", lambda s: CartesioRunner(s, "daqp", True, False)),
    Variant("cartesio 1-level daqp, QP forced", lambda s: CartesioRunner(s, "daqp", True, True)),
    Variant("cartesio HQP piqp", lambda s: CartesioRunner(s, "piqp", False, False)),
    Variant("cartesio HQP daqp", lambda s: CartesioRunner(s, "daqp", False, False)),
    Variant("pink daqp", lambda s: PinkRunner(s, "daqp")),
    Variant("pink piqp", lambda s: PinkRunner(s, "piqp")),
    Variant("mink daqp", lambda s: MinkRunner(s, "daqp")),
)
REFERENCE = "pink daqp"


# --------------------------------------------------------------------------- measuring


@dataclass
class Result:
    """Timing (µs) and final task errors of one variant on one problem."""

    problem: str
    variant: str
    min_us: float
    median_us: float
    p99_us: float
    qp_fraction: float
    errors: dict[str, float] = field(default_factory=dict)
    ratio: float = float("nan")


def time_block(runner: Runner, out: np.ndarray) -> None:
    """Run ``len(out)`` ticks, writing each tick's duration (ns) into ``out``."""
    clock = time.perf_counter_ns
    for i in range(out.size):
        t0 = clock()
        runner.tick()
        out[i] = clock() - t0
        runner.after_tick()


def interleaved_times(runners: list[Runner], ticks: int, block: int) -> list[np.ndarray]:
    """Tick durations (µs) of every runner, timed in alternating blocks of ``block`` ticks.

    Each runner starts from home with the step targets and keeps its own trajectory; the
    blocks alternate so that load from other processes falls on every runner alike. The
    cyclic garbage collector is paused while timing (as ``timeit`` does).
    """
    times = [np.empty(ticks) for _ in runners]
    for runner in runners:
        runner.reset()
    for start in range(0, ticks, block):
        stop = min(start + block, ticks)
        for runner, out in zip(runners, times, strict=True):
            gc.collect()
            gc.disable()
            try:
                time_block(runner, out[start:stop])
            finally:
                gc.enable()
    return [t / 1e3 for t in times]


def warm_up(runner: Runner) -> None:
    """A few ticks of the problem (solver objects, caches), then back to home."""
    time_block(runner, np.empty(WARMUP_TICKS))


def task_errors(setup: Setup, q: np.ndarray) -> dict[str, float]:
    """Worst error per task group at ``q``: position in mm, orientation in mrad."""
    robot = setup.robot
    robot.update(q)
    errors: dict[str, float] = {}

    def keep(key: str, value: float) -> None:
        errors[key] = max(errors.get(key, 0.0), value)

    for task in setup.problem.tasks:
        target = setup.targets[task.label]
        if task.kind == "com":
            keep(f"{task.group} mm", 1e3 * float(np.linalg.norm(target - robot.com())))
        elif task.kind == "frame":
            assert isinstance(target, pin.SE3)
            pose = robot.frame_pose(task.frame)
            if task.rows != "orientation":
                dp = np.linalg.norm(target.translation - pose.translation)
                keep(f"{task.group} mm", 1e3 * float(dp))
            if task.rows != "position":
                dr = np.linalg.norm(pin.log3(target.rotation @ pose.rotation.T))
                keep(f"{task.group} mrad", 1e3 * float(dr))
    return errors


def measure(setup: Setup, variants: Sequence[Variant], ticks: int, block: int) -> list[Result]:
    """Time every variant on one problem (interleaved) and evaluate its final errors."""
    runners = [v.make(setup) for v in variants]
    for runner in runners:
        warm_up(runner)
    all_times = interleaved_times(runners, ticks, block)
    return [
        Result(
            problem=setup.problem.name,
            variant=variant.name,
            min_us=float(times.min()),
            median_us=float(np.median(times)),
            p99_us=float(np.percentile(times, 99)),
            qp_fraction=runner.qp_fraction(),
            errors=task_errors(setup, runner.q_pinocchio()),
        )
        for variant, runner, times in zip(variants, runners, all_times, strict=True)
    ]


def set_ratios(results: list[Result]) -> None:
    """Median of each variant over the reference's median on the same problem."""
    reference = {r.problem: r.median_us for r in results if r.variant == REFERENCE}
    for r in results:
        if r.problem in reference:
            r.ratio = r.median_us / reference[r.problem]


@contextlib.contextmanager
def native_output_captured(sink: list[str]) -> Iterator[None]:
    """Send what C/C++ solvers print (fd 1 and 2) to ``sink`` instead of the terminal."""
    with tempfile.TemporaryFile(mode="w+") as tmp:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            sink += [line.rstrip() for line in tmp if line.strip()]


def summarise_output(lines: list[str], console: Console) -> None:
    """One line per distinct message the solvers printed while timing."""
    if not lines:
        return
    counts: dict[str, int] = {}
    for line in lines:
        counts[line] = counts.get(line, 0) + 1
    console.print(f"[yellow]solvers printed {len(lines)} lines while timing (discarded):")
    for line, n in sorted(counts.items(), key=lambda kv: -kv[1])[:4]:
        console.print(f"  {n:5d} x {line}", markup=False, highlight=False)


def metadata(args: argparse.Namespace) -> dict[str, Any]:
    import daqp  # noqa: F401 - only to be sure the back-end is importable
    import piqp
    import qpsolvers

    return {
        "ticks": args.ticks,
        "block": args.block,
        "warmup": WARMUP_TICKS,
        "dt": DT,
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "versions": {
            "pinocchio": pin.__version__,
            "pink": pink.__version__,
            "mujoco": mujoco.__version__,
            "qpsolvers": qpsolvers.__version__,
            "piqp": getattr(piqp, "__version__", "?"),
        },
    }


# --------------------------------------------------------------------------- output


def _format_errors(errors: dict[str, float]) -> str:
    """``hands 0.12 mm 0.03 mrad; com 0.40 mm`` from ``{"hands mm": 0.12, ...}``."""
    groups: dict[str, list[str]] = {}
    for key, value in errors.items():
        group, unit = key.split()
        groups.setdefault(group, []).append(f"{value:.2f} {unit}")
    return "; ".join(f"{group} {' '.join(parts)}" for group, parts in groups.items())


def print_table(results: list[Result], console: Console) -> None:
    table = Table(title=f"IK tick (kinematics + build + solve + integrate), dt = {DT * 1e3:g} ms")
    for column in ("problem", "library / variant", "min µs", "median µs", "p99 µs"):
        table.add_column(column, justify="left" if "l" in column[:2] else "right")
    table.add_column(f"× {REFERENCE}", justify="right")
    table.add_column("QP ticks", justify="right")
    table.add_column("final errors (worst per group)")
    last = ""
    for r in results:
        if last and r.problem != last:
            table.add_section()
        last = r.problem
        table.add_row(
            r.problem, r.variant, f"{r.min_us:.0f}", f"{r.median_us:.0f}", f"{r.p99_us:.0f}",
            f"{r.ratio:.2f}", f"{100 * r.qp_fraction:.0f}%", _format_errors(r.errors),
        )  # fmt: skip
    console.print(table)


def profile_cartesio(setup: Setup, ticks: int, console: Console) -> None:
    """cProfile of cartesio single-level (daqp) ticks; cumulative per-tick cost."""
    runner = CartesioRunner(setup, "daqp", single_level=True, always_qp=False)
    warm_up(runner)
    runner.reset()
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(ticks):
        runner.tick()
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(18)
    console.print(f"[bold]cProfile, cartesio 1-level daqp on {setup.problem.name}, {ticks} ticks")
    console.print(out.getvalue(), markup=False, highlight=False)


# --------------------------------------------------------------------------- shipped stacks

#: Shipped stacks run by another controller than ``ik`` (the behaviour that uses them loads it).
STACK_CONTROLLERS = {"centauro_wheeled": "wheeled"}
COMPUTE_BUDGET_MS = 0.5  # per 1 kHz tick


def time_stacks(ticks: int) -> list[dict[str, Any]]:
    """Compute time of every shipped stack's control tick, at 1 kHz on the kinematic backend.

    What :class:`~cartesio_cli.runtime.loop.ControlLoop` times as ``last_compute_time``
    (commands, model update, references, solve, integration), with the stack's own targets,
    after a 300-tick warm-up; the cyclic garbage collector is paused as above.
    """
    from cartesio_cli.session import Session
    from cartesio_cli.stack import load_problem

    rows = []
    for path in sorted((ROOT / "stacks").glob("*.yaml")):
        session = Session.build(load_problem(path))
        loop = session.loop
        controller = STACK_CONTROLLERS.get(path.stem)
        if controller is not None:
            loop.load_controller(controller)
        controller = loop.controller.name  # the stack's own (``controller:``) otherwise
        for _ in range(300):
            loop.tick()
        times = np.empty(ticks)
        gc.collect()
        gc.disable()
        try:
            for i in range(ticks):
                loop.tick()
                times[i] = loop.last_compute_time
        finally:
            gc.enable()
        session.close()
        times *= 1e3
        rows.append(
            {
                "stack": path.stem,
                "controller": controller,
                "median_ms": float(np.median(times)),
                "p99_ms": float(np.percentile(times, 99)),
                "max_ms": float(times.max()),
                "over_budget": float(np.mean(times > COMPUTE_BUDGET_MS)),
            }
        )
    return rows


def print_stacks(rows: list[dict[str, Any]], console: Console) -> None:
    table = Table(title="Shipped stacks: compute per 1 kHz tick (kinematic backend)")
    for column in ("stack", "controller", "median ms", "p99 ms", "max ms"):
        table.add_column(column, justify="left" if column in ("stack", "controller") else "right")
    table.add_column(f"ticks > {COMPUTE_BUDGET_MS:g} ms", justify="right")
    for r in rows:
        table.add_row(
            r["stack"], r["controller"], f"{r['median_ms']:.3f}", f"{r['p99_ms']:.3f}",
            f"{r['max_ms']:.2f}", f"{100 * r['over_budget']:.1f}%",
        )  # fmt: skip
    console.print(table)


# --------------------------------------------------------------------------- collision

#: CENTAURO's arms against its legs, pelvis, torso and each other (the head is left out).
COLLISION_ARMS = ["arm[12]_[1-6]", "ball[12]"]
COLLISION_HEAD = ["neck_1", "velodyne_motor", "d435_head_motor", "D435_head_camera_link",
                  "D435i_camera_link"]  # fmt: skip


#: The motion of both arms: sinusoids of this amplitude (rad) on every arm joint, period (ticks).
ARM_AMPLITUDE, ARM_PERIOD = 0.4, 1500
COLLISION_SAFETY, COLLISION_GAIN = 0.02, 0.1  # d_s (m) and bound_scaling, both frameworks
COLLISION_WARMUP = 50
CARTESIO_CAPSULES = "own capsules"


class CartesioCollisionRow:
    """cartesio's CENTAURO collision stack (influence ``d_i``, at most ``max_pairs`` rows;
    no collision constraint if ``max_pairs`` is None) along ``motion``: ``tick(i)`` times
    ``fill()`` (pair search and rows, after the kinematics) and the whole IK solve."""

    def __init__(self, influence: float, max_pairs: int | None, motion: np.ndarray) -> None:
        stack = _centauro_collision_stack(max_pairs or 10)
        stack["Collision"]["influence_distance"] = influence or 0.1
        if max_pairs is None:
            stack["constraints"] = ["JointLimits", "VelocityLimits"]
        self.influence, self.max_pairs, self.motion = influence, max_pairs, motion
        self.controller = IkController(_robot("centauro"), problem_from_dict(stack), DT)
        self.constraint = self.controller.inequalities[0] if max_pairs else None
        self.reset()

    def reset(self) -> None:
        self.fill: list[float] = []
        self.solve: list[float] = []
        self.active: list[int] = []
        self.narrow: list[int] = []

    @property
    def link_pairs(self) -> list[tuple[str, str]]:
        assert self.constraint is not None
        links = self.constraint.capsules.links
        return [(links[i], links[j]) for i, j in self.constraint.pairs]

    def tick(self, i: int) -> None:
        ctl = self.controller
        ctl.robot.update(self.motion[i])
        if self.constraint is not None:
            start = time.perf_counter()
            self.active.append(self.constraint.fill(ctl.G, ctl.h_l, ctl.h_u, DT, i))
            self.fill.append(time.perf_counter() - start)
            # the pairs of its Verlet list (their distances computed together; not timed)
            self.narrow.append(self.constraint.query._candidates.size)
        start = time.perf_counter()
        ctl.solve()
        self.solve.append(time.perf_counter() - start)


def _arm_motion(ticks: int) -> tuple[RobotModel, np.ndarray]:
    """CENTAURO's configurations (ticks × nq) along the arm motion, from home, clipped 1 mrad
    inside the joint limits (``j_arm2_2`` would pass its upper limit: mink's configuration
    limit then has no solution, cartesio's caps the bound)."""
    robot = _robot("centauro")
    joints = [robot.model.joints[robot.model.getJointId(n)] for n in robot.joint_names]
    arm = [j for n, j in zip(robot.joint_names, joints, strict=True) if "j_arm" in n]
    iq, iv = np.array([j.idx_q for j in arm]), np.array([j.idx_v for j in arm])
    phase = np.linspace(0.0, np.pi, iq.size)
    motion = np.tile(robot.q_home, (ticks, 1))
    for i in range(ticks):
        motion[i, iq] += ARM_AMPLITUDE * np.sin(2 * np.pi * i / ARM_PERIOD + phase)
    motion[:, iq] = np.clip(motion[:, iq], robot.q_lower[iv] + 1e-3, robot.q_upper[iv] - 1e-3)
    return robot, motion


def _run_interleaved(rows: Sequence[Any], ticks: int, block: int) -> None:
    """Warm every row up, then run them interleaved in blocks of ``block`` ticks (row A
    ``block`` ticks, row B, ..., repeat) so that load from other processes lands on all."""
    for row in rows:
        for i in range(min(COLLISION_WARMUP, ticks)):
            row.tick(i)
        row.reset()
    gc.collect()
    gc.disable()
    try:
        for start in range(0, ticks, block):
            for row in rows:
                for i in range(start, min(start + block, ticks)):
                    row.tick(i)
    finally:
        gc.enable()


def _us(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q) * 1e6) if len(values) else 0.0


def time_collision(ticks: int, block: int = 100) -> list[dict[str, Any]]:
    """Per-tick cost of CENTAURO's collision avoidance along a motion of both arms
    (sinusoids of 0.4 rad on every arm joint, 1.5 s period, kept inside the joint limits),
    cartesio against mink on the same robot, pairs and configurations; all rows interleaved
    in blocks of ``block`` ticks after a warm-up, cyclic GC paused.

    cartesio (capsules, one per link): no constraint; influence 0.1 m (CartesI/O's example:
    the pairs near at each tick); influence 0.5 m with ``max_pairs`` 10 and 50 (more than 50
    pairs are then within it at every tick, so ``max_pairs`` sets the number of rows).
    ``fill()`` alone and the whole IK solve.

    mink (:mod:`collision_peer`), on each of its geometries: no limit (once); the same
    d_s and d_i (0.1 m and 0.5 m; mink has no ``max_pairs``: every pair within d_i is a
    row); and the d_i at which 10 and 50 pairs are within it (median over the motion).
    ``compute_qp_inequalities`` alone and ``solve_ik``.
    """
    import collision_peer as peer  # bench/ is on sys.path when run as a script

    robot, motion = _arm_motion(ticks)
    cartesio = {
        key: CartesioCollisionRow(influence, pairs, motion)
        for key, (influence, pairs) in {
            "none": (0.0, None), "0.1": (0.1, 50), "10": (0.5, 10), "50": (0.5, 50),
        }.items()
    }  # fmt: skip
    config = robot.config
    v_max = robot.v_max
    velocities = {n: float(v_max[robot.dof_index(n)]) for n in robot.joint_names}
    with tempfile.TemporaryDirectory() as tmp:
        urdf = _kinematic_urdf(config, Path(tmp))
        models = {
            g: peer.scene(urdf, config.floating_base, dict(config.mujoco), g)
            for g in peer.GEOMETRIES
        }
    mink_rows: list[tuple[str, str, Any]] = []  # (geometry, cartesio row compared, row)
    samples = range(0, ticks, max(1, ticks // 30))
    for geometry, model in models.items():
        qmap = QposMap(robot, model)
        qpos = np.array([qmap.to_mujoco(q, model.qpos0) for q in motion])
        peer_row = functools.partial(
            peer.MinkCollisionRow, model, qpos, safety=COLLISION_SAFETY, gain=COLLISION_GAIN,
            velocities=velocities, dt=DT, damping=DAMPING,
        )  # fmt: skip
        if not mink_rows:
            mink_rows.append(("", "none", peer_row([], influence=0.1, collision=False)))
        near = peer_row(cartesio["0.1"].link_pairs, influence=0.1)
        within = peer_row(cartesio["50"].link_pairs, influence=0.5)
        mink_rows += [(geometry, "0.1", near), (geometry, "0.5", within)]
        pairs = within.collision.geom_id_pairs
        for k in ("10", "50"):
            influence = peer.influence_for(model, pairs, [qpos[i] for i in samples], int(k))
            tuned = peer_row(cartesio["50"].link_pairs, influence=influence)
            mink_rows.append((geometry, k, tuned))
    rows: list[Any] = [*cartesio.values(), *(r for _, _, r in mink_rows)]
    _run_interleaved(rows, ticks, block)

    report = []
    for key, c in cartesio.items():
        report.append(
            {
                "framework": "cartesio",
                "geometry": CARTESIO_CAPSULES,
                "influence_m": c.influence,
                "max_pairs": c.max_pairs,
                "active_pairs": int(np.median(c.active)) if c.active else 0,
                "pairs_checked": len(c.constraint.pairs) if c.constraint else 0,
                "narrow_phase_pairs": int(np.median(c.narrow)) if c.narrow else 0,
                "constraint_median_us": _us(c.fill, 50),
                "constraint_p99_us": _us(c.fill, 99),
                "solve_median_us": _us(c.solve, 50),
                "solve_p99_us": _us(c.solve, 99),
                "versus": key,
            }
        )
    for geometry, versus, m in mink_rows:
        types = peer.geometry_types(m.model, m.collision.geom_id_pairs) if m.collision else {}
        report.append(
            {
                "framework": "mink",
                "geometry": peer.GEOMETRIES[geometry][0] if geometry else "",
                "geom_types": types,
                "influence_m": m.influence if m.collision else 0.0,
                "max_pairs": None,
                "active_pairs": int(np.median(m.active)) if m.active else 0,
                "pairs_checked": m.pairs_checked,
                "narrow_phase_pairs": int(np.median(m.narrow)) if m.narrow else 0,
                "constraint_median_us": _us(m.constraint, 50),
                "constraint_p99_us": _us(m.constraint, 99),
                "solve_median_us": _us(m.solve, 50),
                "solve_p99_us": _us(m.solve, 99),
                "versus": versus,
            }
        )
    _collision_ratios(report)
    return report


def _collision_ratios(report: list[dict[str, Any]]) -> None:
    """Each row's marginal cost (its IK solve − its framework's solve without collision) and
    its ratios to the cartesio row named by ``versus``."""
    reference = {r["versus"]: r for r in report if r["framework"] == "cartesio"}
    reference["0.5"] = reference["50"]  # mink at d_i 0.5 m: every pair within it
    bare = {r["framework"]: r["solve_median_us"] for r in report if not r["pairs_checked"]}
    for r in report:
        r["marginal_median_us"] = r["solve_median_us"] - bare[r["framework"]]
    for r in report:
        c = reference[r["versus"]]
        for key in ("constraint_median_us", "solve_median_us", "marginal_median_us"):
            ratio_key = key.removesuffix("_median_us") + "_ratio"
            r[ratio_key] = r[key] / c[key] if c[key] > 0 else None


def _robot(name: str) -> RobotModel:
    return RobotModel(RobotConfig.load(ROOT / "robots" / f"{name}.yaml"))


def _centauro_collision_stack(max_pairs: int) -> dict[str, Any]:
    held = {"type": "Cartesian", "lambda": 0.1}
    return {
        "stack": [[f"Wheel{i}" for i in range(1, 5)], ["Postural"]],
        "constraints": ["JointLimits", "VelocityLimits", "Collision"],
        **{f"Wheel{i}": {**held, "distal_link": f"contact_{i}"} for i in range(1, 5)},
        "Postural": {"type": "Postural", "lambda": 0.01},
        "JointLimits": {"type": "JointLimits"},
        "VelocityLimits": {"type": "VelocityLimits"},
        "Collision": {
            "type": "CollisionConstraint",
            "distance_threshold": COLLISION_SAFETY,
            "bound_scaling": COLLISION_GAIN,
            "influence_distance": 0.5,
            "max_pairs": max_pairs,
            "whitelist": COLLISION_ARMS,
            "blacklist": COLLISION_HEAD,
        },
    }


def print_collision(rows: list[dict[str, Any]], console: Console) -> None:
    table = Table(
        title="CENTAURO collision avoidance, cartesio vs mink (same pairs and configurations; "
        "µs; marginal = solve − its framework's solve without; × = ratio to the cartesio row)"
    )
    for column in ("framework", "geometry", "d_i m", "cap", "active", "checked", "narrow",
                   "constr p50", "constr p99", "solve p50", "solve p99", "marginal",
                   "× constr", "× solve", "× marginal", "vs cartesio"):  # fmt: skip
        table.add_column(column, justify="left" if column in ("framework", "geometry") else "right")

    def ratio(value: float | None) -> str:
        return "" if value is None else f"{value:.2f}"

    names = {"none": "none", "0.1": "d_i 0.1", "0.5": "50 rows", "10": "10 rows", "50": "50 rows"}
    last: tuple[str, str] | None = None
    for r in rows:
        if last and (r["framework"], r["geometry"]) != last:
            table.add_section()
        last = (r["framework"], r["geometry"])
        table.add_row(
            r["framework"], r["geometry"], f"{r['influence_m']:.3g}", str(r["max_pairs"] or "—"),
            str(r["active_pairs"]), str(r["pairs_checked"]), str(r["narrow_phase_pairs"]),
            f"{r['constraint_median_us']:.0f}", f"{r['constraint_p99_us']:.0f}",
            f"{r['solve_median_us']:.0f}", f"{r['solve_p99_us']:.0f}",
            f"{r['marginal_median_us']:.0f}",
            ratio(r["constraint_ratio"]), ratio(r["solve_ratio"]), ratio(r["marginal_ratio"]),
            names[r["versus"]],
        )  # fmt: skip
    console.print(table)
    console.print(
        "cartesio: one capsule per link (its own fit), influence d_i, at most 'cap' rows (the "
        "closest); mink: MuJoCo geoms of the backend's model (meshes: convex hulls of the URDF "
        "collision meshes; file boxes: the robot file's primitive boxes; MJ capsules: capsules "
        "MuJoCo fits to the meshes; wrist balls stay meshes and wheels cylinders in the last "
        "two), every pair within d_i is a row (no cap; its rows at the tuned "
        "d_i have 10 / 50 within it); narrow = pairs whose distance is computed per tick "
        "(cartesio: its Verlet list, vectorised; mink: its broadphase survivors, one "
        "mj_geomDistance call each)."
    )


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000, help="timed ticks per run (>= 2000)")
    parser.add_argument("--block", type=int, default=100, help="ticks per interleaved block")
    parser.add_argument("--json", type=Path, help="write the results to this file")
    parser.add_argument("--problems", nargs="*", default=list(PROBLEMS), choices=list(PROBLEMS))
    parser.add_argument("--profile", action="store_true", help="cProfile cartesio on CENTAURO")
    parser.add_argument(
        "--stacks", action="store_true", help="also time every shipped stack's control tick"
    )
    parser.add_argument(
        "--collision", action="store_true", help="also time CENTAURO's collision constraint"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    console = Console(width=180)
    results: list[Result] = []
    chatter: list[str] = []
    for name in args.problems:
        setup = make_setup(PROBLEMS[name]())
        start = _format_errors(task_errors(setup, setup.q_home))
        console.log(
            f"{name}: timing {len(VARIANTS)} variants x {args.ticks} ticks; at tick 0: {start}"
        )
        with native_output_captured(chatter):
            results += measure(setup, VARIANTS, args.ticks, args.block)
    set_ratios(results)
    if results:
        print_table(results, console)
    summarise_output(chatter, console)
    stacks: list[dict[str, Any]] = []
    if args.stacks:
        console.log(f"shipped stacks: {args.ticks} ticks each")
        stacks = time_stacks(args.ticks)
        print_stacks(stacks, console)
    collision: list[dict[str, Any]] = []
    if args.collision:
        console.log(f"collision avoidance, cartesio vs mink: {args.ticks} ticks per row")
        collision = time_collision(args.ticks, args.block)
        print_collision(collision, console)
    if args.json:
        report: dict[str, Any] = {"meta": metadata(args), "results": [asdict(r) for r in results]}
        if stacks:
            report["stacks"] = stacks
        if collision:
            report["collision"] = collision
        args.json.write_text(json.dumps(report, indent=2))
    if args.profile:
        profile_cartesio(make_setup(_centauro()), 500, console)


if __name__ == "__main__":
    main()
