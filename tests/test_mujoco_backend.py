"""MuJoCo backend and rendering on real robots (CENTAURO, G1, Panda) with the real IK."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import pinocchio as pin  # noqa: E402

from cartesio_cli.backends.mujoco import MujocoBackend  # noqa: E402
from cartesio_cli.backends.mujoco_options import MujocoOptions  # noqa: E402
from cartesio_cli.backends.mujoco_scene import sensor_names  # noqa: E402
from cartesio_cli.controllers.ik import IkController  # noqa: E402
from cartesio_cli.robot.config import RobotConfig  # noqa: E402
from cartesio_cli.robot.model import RobotModel  # noqa: E402
from cartesio_cli.stack import load_problem, problem_from_dict  # noqa: E402
from cartesio_cli.stack.scene import SceneObject  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DT = 0.005  # control period of the IK loops (5 physics steps of 1 ms)
WHEELS = ("j_wheel_1", "j_wheel_2", "j_wheel_3", "j_wheel_4")

PANDA_STACK: dict[str, Any] = {
    "stack": [["Hand"], ["Postural"]],
    "constraints": ["JointLimits", "VelocityLimits"],
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.05},
    "Postural": {"type": "Postural", "lambda": 0.01},
    "JointLimits": {"type": "JointLimits"},
    "VelocityLimits": {"type": "VelocityLimits", "bound_scaling": 0.5},
}


def _robot(name: str) -> RobotModel:
    return RobotModel(RobotConfig.load(REPO / "robots" / f"{name}.yaml"))


@pytest.fixture(scope="module")
def centauro() -> RobotModel:
    return _robot("centauro")


def _tilt_deg(backend: MujocoBackend) -> float:
    """Angle between the base z axis and the world vertical."""
    z_axis = backend.base_pose().rotation[:, 2]
    return float(np.degrees(np.arccos(np.clip(z_axis[2], -1.0, 1.0))))


def _base_z(backend: MujocoBackend) -> float:
    return float(backend.base_pose().translation[2])


class OpenLoop:
    """The IK integrates its own q; MuJoCo's servos follow (q, v) as references."""

    def __init__(self, robot: RobotModel, backend: MujocoBackend, ctl: IkController) -> None:
        self.robot, self.backend, self.ctl = robot, backend, ctl
        self.q = robot.q_home.copy()

    def run(self, seconds: float, before_tick: Callable[[float], None] | None = None) -> None:
        """Run ``seconds`` of control; ``before_tick(alpha)`` gets the tick's time in [0, 1]."""
        ticks = round(seconds / DT)
        for i in range(ticks):
            if before_tick is not None:
                before_tick((i + 1) / ticks)
            self.robot.update(self.q)
            v = self.ctl.solve().x
            self.q = self.robot.integrate(self.q, v, DT)
            self.backend.write(self.q, v)
            self.backend.step(DT)


def _ramp(task: Any, offset: np.ndarray) -> Callable[[float], None]:
    """Reference moving linearly from the current one by ``offset`` (world frame)."""
    start = task.reference.copy()

    def set_reference(alpha: float) -> None:
        task.reference = pin.SE3(start.rotation, start.translation + alpha * offset)

    return set_reference


# ------------------------------------------------------------------ state mapping


def test_read_at_home_matches_q_home(centauro: RobotModel) -> None:
    backend = MujocoBackend(centauro)
    state = backend.read()
    assert state.time == 0.0
    assert state.q.shape == (centauro.nq,) and state.v.shape == (centauro.nv,)
    # Pinocchio's ground frames (wheel contact points) and MuJoCo's wheel cylinders agree.
    np.testing.assert_allclose(state.q, centauro.q_home, atol=1e-6)
    np.testing.assert_allclose(state.v, 0.0, atol=1e-12)
    assert set(state.sensors) == set(sensor_names(MujocoOptions.from_dict(centauro.config.mujoco)))
    assert state.sensors["imu_quat"] == pytest.approx([1.0, 0.0, 0.0, 0.0])
    # every link where Pinocchio puts it
    for link in ("arm1_8", "arm2_8", "wheel_1", "pelvis"):
        np.testing.assert_allclose(
            backend.body_pose(link).homogeneous, centauro.frame_pose(link).homogeneous, atol=1e-6
        )


def test_base_velocity_is_pinocchio_base_frame(centauro: RobotModel) -> None:
    """Base twist in the base frame: check against a finite difference of the measured q."""
    backend = MujocoBackend(centauro)
    q = centauro.q_home.copy()
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)).coeffs()  # face +y
    backend.set_state(q)
    v_ref = np.zeros(centauro.nv)
    v_ref[[centauro.dof_index(w) for w in WHEELS]] = 3.0  # spins and drifts on its wheels
    for _ in range(100):
        backend.write(q, v_ref)
        backend.step(DT)
    before = backend.read()
    backend.step(backend.timestep)  # one physics step: q1 = q0 + h v1 (semi-implicit Euler)
    after = backend.read()
    h = backend.timestep
    rot0 = pin.Quaternion(before.q[3:7]).matrix()
    rot1 = pin.Quaternion(after.q[3:7]).matrix()
    fd = np.empty(centauro.nv)
    fd[:3] = rot1.T @ (after.q[:3] - before.q[:3]) / h  # world displacement, base axes
    fd[3:6] = pin.log3(rot0.T @ rot1) / h
    fd[6:] = (after.q[7:] - before.q[7:]) / h
    assert np.abs(after.v[3:6]).max() > 0.1 and np.abs(after.v[:3]).max() > 0.01  # it moves
    np.testing.assert_allclose(after.v, fd, atol=1e-8)
    # and it is not the world-frame velocity MuJoCo stores
    assert np.abs(backend.data.qvel[:3] - after.v[:3]).max() > 1e-3
    # Pinocchio's own difference agrees to first order
    np.testing.assert_allclose(
        after.v, pin.difference(centauro.model, before.q, after.q) / h, atol=1e-4
    )


def test_g1_home_mapping() -> None:
    robot = _robot("g1")
    backend = MujocoBackend(robot)
    q = backend.read().q
    np.testing.assert_allclose(q[7:], robot.q_home[7:], atol=1e-12)
    np.testing.assert_allclose(q[:2], robot.q_home[:2], atol=1e-12)
    np.testing.assert_allclose(q[3:7], robot.q_home[3:7], atol=1e-12)
    # robots/g1.yaml grounds the ankle frames, MuJoCo the sole boxes: a few cm apart
    assert abs(q[2] - robot.q_home[2]) < 0.05


def test_deterministic_and_reset(centauro: RobotModel) -> None:
    def run(backend: MujocoBackend) -> np.ndarray:
        arm = centauro.dof_index("j_arm1_4") + 1  # q index = v index + 1 (free flyer)
        for i in range(round(1.0 / DT)):
            q = centauro.q_home.copy()
            q[arm] += 0.5 * np.sin(2 * np.pi * i * DT)
            backend.write(q, np.zeros(centauro.nv))
            backend.step(DT)
        return backend.data.qpos.copy()

    first = MujocoBackend(centauro)
    qpos = run(first)
    assert first.time == pytest.approx(1.0)
    np.testing.assert_array_equal(run(MujocoBackend(centauro)), qpos)
    first.reset()
    assert first.time == 0.0
    np.testing.assert_allclose(first.read().q, centauro.q_home, atol=1e-6)
    np.testing.assert_array_equal(run(first), qpos)


def test_scene_objects_ground_truth() -> None:
    robot = _robot("panda")
    box = SceneObject(name="box", size=(0.1, 0.1, 0.1), pos=(0.5, 0.0, 0.05))
    backend = MujocoBackend(robot, objects=[box], feedback=True)
    assert backend.feedback is True
    for _ in range(100):
        backend.write(robot.q_home, np.zeros(robot.nv))
        backend.step(DT)
    pose = backend.object_poses()["box"]
    np.testing.assert_allclose(pose.translation, [0.5, 0.0, 0.05], atol=2e-3)
    force = backend.contact_forces()[("world", "box")]
    assert force[2] == pytest.approx(box.mass * 9.81, rel=0.02)


# ------------------------------------------------------------------ standing and tracking


def test_centauro_ik_open_loop(centauro: RobotModel) -> None:
    """10 s at home, then both hands 15 cm down (2 s ramp): MuJoCo follows the IK."""
    backend = MujocoBackend(centauro)  # arm gravity feedforward from robots/centauro.yaml
    ctl = IkController(centauro, load_problem(REPO / "stacks" / "centauro.yaml"), DT)
    loop = OpenLoop(centauro, backend, ctl)
    z0 = _base_z(backend)
    wall = time.perf_counter()
    loop.run(10.0)
    drift = abs(_base_z(backend) - z0)
    assert drift < 0.01, f"pelvis height drift {drift * 1e3:.1f} mm"
    assert _tilt_deg(backend) < 5.0
    down = np.array([0.0, 0.0, -0.15])
    ramps = [_ramp(ctl.task(label), down) for label in ("LeftArm", "RightArm")]

    def move(alpha: float) -> None:
        for ramp in ramps:
            ramp(min(1.0, alpha * 5.0 / 2.0))  # 2 s ramp, then 3 s settling

    loop.run(5.0, move)
    wall = time.perf_counter() - wall
    assert _tilt_deg(backend) < 5.0
    for label, link in (("LeftArm", "arm1_8"), ("RightArm", "arm2_8")):
        task: Any = ctl.task(label)
        reference = task.reference.translation
        error = np.linalg.norm(backend.body_pose(link).translation - reference)
        assert error < 0.01, f"{link}: {error * 1e3:.1f} mm from the IK reference"
    print(f"centauro: drift {drift * 1e3:.1f} mm, 15 s sim in {wall:.1f} s wall")


def test_panda_tracks_pose() -> None:
    robot = _robot("panda")
    backend = MujocoBackend(robot)
    ctl = IkController(robot, problem_from_dict(PANDA_STACK), DT)
    ramp = _ramp(ctl.task("Hand"), np.array([0.10, 0.0, 0.10]))
    loop = OpenLoop(robot, backend, ctl)
    loop.run(3.0, lambda alpha: ramp(min(1.0, 2.0 * alpha)))
    hand: Any = ctl.task("Hand")
    target = hand.reference
    measured = backend.body_pose("panda_hand_tcp")
    assert np.linalg.norm(measured.translation - target.translation) < 0.005
    assert np.linalg.norm(pin.log3(measured.rotation.T @ target.rotation)) < 0.01


def test_g1_stands_under_position_control() -> None:
    robot = _robot("g1")
    backend = MujocoBackend(robot)
    z0 = _base_z(backend)
    for _ in range(round(5.0 / DT)):
        backend.write(robot.q_home, np.zeros(robot.nv))
        backend.step(DT)
    assert abs(_base_z(backend) - z0) < 0.02
    assert _tilt_deg(backend) < 5.0
    feet = {"left_ankle_roll_link", "right_ankle_roll_link"}
    assert backend.contact_bodies() == feet
    forces = backend.contact_forces()
    weight = float(backend.model.body_subtreemass[backend.base_body]) * 9.81
    assert sum(forces[("world", f)][2] for f in feet) == pytest.approx(weight, rel=0.05)
    sensors = backend.read().sensors
    for foot in feet:  # MuJoCo convention: the leg pushes the foot down
        assert sensors[f"{foot}_force"][2] < -0.3 * weight / 2


# ------------------------------------------------------------------ rendering


def _renderer(model: Any, **kw: Any) -> Any:
    render = pytest.importorskip("cartesio_cli.backends.render")
    try:
        return render.Renderer(model, **kw)
    except render.RenderUnavailableError as exc:
        pytest.skip(f"no OpenGL backend: {exc}")


def test_render_frame_not_blank(centauro: RobotModel, tmp_path: Path) -> None:
    backend = MujocoBackend(centauro)
    renderer = _renderer(backend.model)
    image = renderer.snapshot(backend.data, tmp_path / "centauro.png")
    renderer.close()
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    assert image.std() > 10.0 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50
    assert (tmp_path / "centauro.png").stat().st_size > 1000


def test_video_at_video_rate(centauro: RobotModel, tmp_path: Path) -> None:
    """3 s of simulation at 30 fps: about 90 frames, readable back."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from cartesio_cli.backends.render import VideoWriter

    backend = MujocoBackend(centauro)
    renderer = _renderer(backend.model, width=160, height=120)  # software GL: keep it small
    path = tmp_path / "centauro.mp4"
    with VideoWriter(path, fps=30) as video:
        for _ in range(round(3.0 / DT)):
            backend.write(centauro.q_home, np.zeros(centauro.nv))
            backend.step(DT)
            video.record(renderer, backend.data)
    renderer.close()
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8) for f in reader]
    assert tuple(meta["size"]) == (160, 120)
    assert meta["fps"] == pytest.approx(30.0)
    assert abs(len(frames) - 90) <= 2 and len(frames) == video.frames
    assert frames[-1].std() > 10.0
