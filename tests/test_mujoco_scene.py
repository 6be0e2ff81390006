"""Tests of the MuJoCo scene builder on real robots (CENTAURO, G1, Panda)."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

mujoco = pytest.importorskip("mujoco")

from cartesio_cli.backends.mujoco_home import (  # noqa: E402
    FREE_JOINT_NAME,
    home_ctrl,
    home_state,
    joint_address_map,
)
from cartesio_cli.backends.mujoco_options import MujocoOptions  # noqa: E402
from cartesio_cli.backends.mujoco_scene import build_scene, sensor_names  # noqa: E402
from cartesio_cli.errors import CartesioError  # noqa: E402
from cartesio_cli.robot.resources import resolve_uri  # noqa: E402
from cartesio_cli.stack.scene import SceneObject, scene_objects_from_list  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ERD = "package://example-robot-data/robots/"

CENTAURO_YAML = """
mujoco:
  timestep: 0.001
  integrator: implicitfast
  armature: 0.05
  joint_damping: 0.5
  default_gains: {kp: 300, kv: 10}
  gains:
    - {joints: ["hip_.*", "knee_pitch_.*", "ankle_pitch_.*"], kp: 3000, kv: 60}
    - {joints: ["ankle_yaw_.*"], kp: 500, kv: 10}
    - {joints: ["torso_yaw", "j_arm._[1-4]"], kp: 1000, kv: 30}
  wheel_joints: ["j_wheel_[1-4]"]
  wheel_kv: 30
  wheel_radius: 0.124
  wheel_width: 0.03
  contact: {friction: [1.0, 0.005, 0.0001], solref: [0.02, 1.0], condim: 3}
  collision:
    default: primitive
    self_collision: false
    links: [{links: ["wheel_[1-4]", "ball[12]"], mode: mesh}]
  wrist_sensors: [ball1, ball2]
  imu_link: imu_link
"""

G1_YAML = """
mujoco:
  timestep: 0.001
  armature: 0.01
  default_gains: {kp: 100, kv: 3}
  gains:
    - {joints: [".*_hip_.*", ".*_knee_joint"], kp: 500, kv: 15}
    - {joints: [".*_ankle_.*"], kp: 300, kv: 10}
    - {joints: ["waist_.*"], kp: 400, kv: 15}
    - {joints: [".*_wrist_.*"], kp: 30, kv: 1}
  contact: {friction: [1.0, 0.005, 0.0001], condim: 3}
  collision:
    default: primitive
    self_collision: false
    links: [{links: [".*_ankle_roll_link"], mode: mesh}]
  foot_sensors: [left_ankle_roll_link, right_ankle_roll_link]
  wrist_sensors: [left_wrist_yaw_link, right_wrist_yaw_link]
  imu_link: imu_in_pelvis
"""

PANDA_YAML = """
mujoco:
  timestep: 0.001
  armature: 0.1
  gravity_compensation: true
  default_gains: {kp: 2000, kv: 200}
  gains:
    - {joints: ["panda_joint[1-4]"], kp: 4500, kv: 450}
    - {joints: ["panda_finger_joint[12]"], kp: 1000, kv: 50}
  collision: {default: mesh, self_collision: false}
  wrist_sensors: [panda_hand]
"""

G1_FALLBACK_HOME = {
    f"{side}_{joint}": value
    for side in ("left", "right")
    for joint, value in (
        ("hip_pitch_joint", -0.3),
        ("knee_joint", 0.6),
        ("ankle_pitch_joint", -0.3),
    )
}
PANDA_HOME = {
    "panda_joint2": -0.785398,
    "panda_joint4": -2.35619,
    "panda_joint6": 1.5707,
    "panda_joint7": 0.785398,
    "panda_finger_joint1": 0.001,
}


def _erd(rel: str) -> Path:
    return resolve_uri(ERD + rel)


def _options(text: str) -> MujocoOptions:
    return MujocoOptions.from_dict(yaml.safe_load(text)["mujoco"])


def _srdf_home(path: Path, state: str) -> dict[str, float]:
    for group_state in ET.parse(path).getroot().iter("group_state"):
        if group_state.get("name") == state:
            return {
                j.get("name", ""): float(j.get("value", "0")) for j in group_state.iter("joint")
            }
    raise KeyError(state)


def _simulate(model: Any, seconds: float, probe: Any = None, every: int = 100) -> Any:
    """Run from the home keyframe holding ctrl; call ``probe(data)`` every ``every`` steps."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    for step in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        if probe is not None and step % every == 0:
            probe(data)
    return data


def _tilt_deg(data: Any, body: int) -> float:
    return float(np.degrees(np.arccos(np.clip(data.xmat[body][8], -1.0, 1.0))))


def _floor_contact_bodies(model: Any, data: Any) -> set[str]:
    floor = model.geom("floor").id
    bodies = set()
    for contact in data.contact[: data.ncon]:
        if floor in (contact.geom1, contact.geom2):
            other = contact.geom2 if contact.geom1 == floor else contact.geom1
            bodies.add(model.body(int(model.geom_bodyid[other])).name)
    return bodies


@pytest.fixture(scope="module")
def centauro() -> tuple[Any, MujocoOptions]:
    options = _options(CENTAURO_YAML)
    home = _srdf_home(_erd("centauro_description/srdf/centauro.srdf"), "homing_nominal")
    model = build_scene(_erd("centauro_description/urdf/centauro.urdf"), True, home, options)
    return model, options


# --------------------------------------------------------------------------- options


def test_options_defaults_and_parsing() -> None:
    assert MujocoOptions.from_dict(None).timestep == 0.001
    options = _options(CENTAURO_YAML)
    assert options.gains_for("knee_pitch_2").kp == 3000
    assert options.gains_for("j_arm1_5").kp == 300  # default
    assert options.is_wheel("j_wheel_3") and not options.is_wheel("ankle_yaw_3")
    assert options.collision.mode_for("wheel_1") == "mesh"
    assert options.collision.mode_for("knee_1") == "primitive"
    assert MujocoOptions.from_dict({"collision": "none"}).collision.default == "none"


@pytest.mark.parametrize(
    ("section", "key"),
    [
        ({"timestep": "fast"}, "timestep"),
        ({"tiemstep": 0.001}, "tiemstep"),
        ({"gains": [{"joints": ["a"], "kq": 1}]}, "kq"),
        ({"gains": [{"kp": 1}]}, "joints"),
        ({"wheel_joints": "j_wheel_(["}, "wheel_joints"),
        ({"collision": {"default": "meshes"}}, "collision.default"),
        ({"contact": {"condim": 2}}, "contact.condim"),
        ({"visual_meshes": 1}, "visual_meshes"),
    ],
)
def test_options_errors_name_the_key(section: dict[str, Any], key: str) -> None:
    with pytest.raises(CartesioError, match=key.replace("(", r"\(").replace("[", r"\[")):
        MujocoOptions.from_dict(section)


def test_a_misspelt_option_suggests_the_key() -> None:
    with pytest.raises(CartesioError, match="unknown key 'tiemstep'") as info:
        MujocoOptions.from_dict({"tiemstep": 0.001})
    assert info.value.suggestions == ["timestep"]


@pytest.mark.parametrize("robot", ["centauro", "g1", "panda"])
def test_robot_yaml_mujoco_section_parses(robot: str) -> None:
    path = REPO / "robots" / f"{robot}.yaml"
    if not path.exists():
        pytest.skip(f"{path} not written yet")
    section = (yaml.safe_load(path.read_text()) or {}).get("mujoco")
    if section is None:
        pytest.skip(f"{path} has no mujoco: section")
    MujocoOptions.from_dict(section)


# --------------------------------------------------------------------------- CENTAURO


def test_centauro_model_structure(centauro: tuple[Any, MujocoOptions]) -> None:
    model, options = centauro
    bodies = {model.body(i).name for i in range(model.nbody)}
    assert {"arm1_8", "arm2_8", "ball1_tip", "contact_1", "imu_link", "pelvis"} <= bodies
    assert model.joint(FREE_JOINT_NAME).type == mujoco.mjtJoint.mjJNT_FREE
    assert model.nu == 39 and model.nq == 46
    addresses = joint_address_map(model)
    assert len(addresses) == 40 and addresses[FREE_JOINT_NAME] == (0, 0)
    for i in range(1, 5):
        wheel = model.joint(f"j_wheel_{i}")
        assert not wheel.limited
        assert model.actuator(f"j_wheel_{i}").biasprm[1] == 0  # velocity actuator
    knee = model.actuator("knee_pitch_1")
    np.testing.assert_allclose(knee.ctrlrange, model.joint("knee_pitch_1").range)
    np.testing.assert_allclose(knee.gainprm[0], 3000)
    for name in sensor_names(options):
        assert model.sensor(name).id >= 0
    qpos = home_state(model)
    assert qpos[addresses["knee_pitch_1"][0]] == pytest.approx(-1.55576)
    assert home_ctrl(model)[knee.id] == pytest.approx(-1.55576)


@pytest.mark.slow
def test_centauro_holds_home(centauro: tuple[Any, MujocoOptions]) -> None:
    model, _ = centauro
    pelvis = model.body("pelvis").id
    heights: list[float] = []
    tilts: list[float] = []

    def probe(data: Any) -> None:
        heights.append(float(data.xpos[pelvis][2]))
        tilts.append(_tilt_deg(data, pelvis))

    z0 = home_state(model)[2]
    start = time.perf_counter()
    data = _simulate(model, 10.0, probe)
    wall = time.perf_counter() - start
    print(f"\nCENTAURO: {10.0 / wall:.1f} sim s / wall s, pelvis z {z0:.4f} -> {heights[-1]:.4f}")
    assert max(abs(h - z0) for h in heights) < 0.01
    assert max(tilts) < 5.0
    touching = _floor_contact_bodies(model, data)
    assert touching == {f"wheel_{i}" for i in range(1, 5)}


# --------------------------------------------------------------------------- G1


@pytest.mark.slow
def test_g1_stands() -> None:
    srdf = REPO / "robots" / "g1.srdf"
    home = _srdf_home(srdf, "home") if srdf.exists() else G1_FALLBACK_HOME
    options = _options(G1_YAML)
    model = build_scene(_erd("g1_description/urdf/g1_29dof_rev_1_0.urdf"), True, home, options)
    pelvis = model.body("pelvis").id
    lowest: list[float] = []
    tilts: list[float] = []

    def probe(data: Any) -> None:
        lowest.append(float(data.xpos[pelvis][2]))
        tilts.append(_tilt_deg(data, pelvis))

    data = _simulate(model, 5.0, probe)
    assert min(lowest) > 0.6
    assert max(tilts) < 10.0
    assert _floor_contact_bodies(model, data) == {"left_ankle_roll_link", "right_ankle_roll_link"}
    weight = float(np.sum(model.body_mass)) * 9.81
    feet = [data.sensor(f"{s}_ankle_roll_link_force").data[2] for s in ("left", "right")]
    assert -sum(feet) == pytest.approx(weight, rel=0.15)  # both feet carry the robot


# --------------------------------------------------------------------------- Panda + objects


def _panda(objects: list[SceneObject]) -> Any:
    path = _erd("panda_description/urdf/panda.urdf")
    return build_scene(path, False, PANDA_HOME, _options(PANDA_YAML), objects)


def test_panda_holds_pose() -> None:
    model = _panda([])
    assert FREE_JOINT_NAME not in joint_address_map(model)
    target = home_state(model, {"panda_joint1": 0.3, "panda_joint2": -0.5, "panda_joint4": -2.0})
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = home_ctrl(model, target)
    for _ in range(2000):
        mujoco.mj_step(model, data)
    addresses = joint_address_map(model)
    for i in range(1, 8):
        adr = addresses[f"panda_joint{i}"][0]
        assert abs(data.qpos[adr] - target[adr]) < 1e-2


def test_box_rests_on_ground_deterministically() -> None:
    box = SceneObject(name="box", size=(0.1, 0.1, 0.1), mass=3.0, pos=(0.7, 0.3, 0.15))
    table = scene_objects_from_list(
        [
            {
                "name": "table",
                "type": "table",
                "size": [0.6, 0.8, 0.4],
                "pose": [1.6, 0, 0],
                "fixed": True,
            }
        ]
    )
    runs = []
    for _ in range(2):
        model = _panda([box, *table])
        data = _simulate(model, 1.0)
        runs.append(data.qpos.copy())
    body = model.body("box").id
    assert model.body_mass[body] == pytest.approx(3.0)
    assert data.xpos[body][2] == pytest.approx(0.05, abs=2e-3)
    assert np.linalg.norm(data.cvel[body]) < 1e-3
    assert "box" in _floor_contact_bodies(model, data)
    np.testing.assert_array_equal(runs[0], runs[1])


# --------------------------------------------------------------------------- pads, cone, solimp


def test_contact_pads_friction_cone_and_solimp_reach_the_model() -> None:
    srdf = REPO / "robots" / "g1.srdf"
    home = _srdf_home(srdf, "home") if srdf.exists() else G1_FALLBACK_HOME
    section = dict(yaml.safe_load((REPO / "robots" / "g1.yaml").read_text())["mujoco"])
    section["contact"] = {**section["contact"], "solimp": [0.8, 0.9, 0.002]}
    section["contact_pads"] = [
        {"link": "left_rubber_hand", "size": [0.06, 0.03, 0.05], "pos": [0.06, -0.015, 0.01]},
        {"link": "right_rubber_hand", "shape": "sphere", "size": [0.02], "friction": 2.0},
    ]
    options = MujocoOptions.from_dict(section)
    model = build_scene(_erd("g1_description/urdf/g1_29dof_rev_1_0.urdf"), True, home, options)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == pytest.approx(section["impratio"])
    left = model.geom("left_rubber_hand_pad0")
    assert model.body(left.bodyid[0]).name == "left_rubber_hand"
    np.testing.assert_allclose(left.size, [0.06, 0.03, 0.05])
    np.testing.assert_allclose(left.pos, [0.06, -0.015, 0.01])
    assert left.contype[0] != 0 and left.conaffinity[0] != 0  # collides with the world
    np.testing.assert_allclose(left.solimp, [0.8, 0.9, 0.002, 0.5, 2.0])  # MuJoCo's 5 terms
    right = model.geom("right_rubber_hand_pad1")
    assert right.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert right.friction[0] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("pad", "message"),
    [
        ({"link": "hand", "shape": "cone", "size": [0.1]}, "contact_pads\\[0\\].shape"),
        ({"link": "hand"}, "needs 'link' and 'size'"),
        ({"link": "hand", "size": [0.1, 0.1]}, "contact_pads\\[0\\].size"),
        ({"link": "hand", "size": [0.1, 0.0, 0.1]}, "contact_pads\\[0\\].size\\[1\\] .* got 0"),
        ({"link": "hand", "size": [0.1, 0.1, 0.1], "rpy": [0, 0]}, "contact_pads\\[0\\].rpy"),
    ],
)
def test_contact_pad_errors_name_the_key(pad: dict[str, Any], message: str) -> None:
    with pytest.raises(CartesioError, match=message):
        MujocoOptions.from_dict({"contact_pads": [pad]})


def test_a_pad_on_an_unknown_link_fails_at_build() -> None:
    options = MujocoOptions.from_dict({"contact_pads": [{"link": "palm", "size": [0.1, 0.1, 0.1]}]})
    with pytest.raises(ValueError, match="contact_pads\\[0\\].link.*'palm'"):
        build_scene(_erd("panda_description/urdf/panda.urdf"), False, PANDA_HOME, options)


# --------------------------------------------------------------------------- mesh URIs


def test_mesh_uris_follow_the_one_search_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The scene resolves meshes like every reader: environment, the URDF's folders, data."""
    mesh = resolve_uri(ERD + "panda_description/meshes/collision/link0.stl")
    urdf_dir = tmp_path / "my_robot" / "urdf"
    urdf_dir.mkdir(parents=True)
    (tmp_path / "my_robot" / "meshes").mkdir()
    (tmp_path / "my_robot" / "meshes" / "base.stl").write_bytes(mesh.read_bytes())
    (tmp_path / "env" / "my_robot").mkdir(parents=True)  # an overlay without the mesh
    urdf = urdf_dir / "robot.urdf"
    urdf.write_text(
        '<robot name="r"><link name="base"><collision><geometry>'
        '<mesh filename="package://my_robot/meshes/base.stl"/></geometry></collision>'
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"'
        ' iyz="0"/></inertial></link></robot>'
    )
    monkeypatch.setenv("CARTESIO_PACKAGE_PATH", str(tmp_path / "env"))
    model = build_scene(urdf, False, {}, MujocoOptions())  # found next to the URDF
    assert model.nmesh == 1 and model.mesh_vertnum[0] > 0
    (tmp_path / "env" / "my_robot" / "meshes").mkdir()
    (tmp_path / "env" / "my_robot" / "meshes" / "base.stl").write_bytes(mesh.read_bytes())
    near = resolve_uri("package://my_robot/meshes/base.stl", urdf_dir)
    assert near == (tmp_path / "env" / "my_robot" / "meshes" / "base.stl").resolve()  # env first
    with pytest.raises(CartesioError, match="package 'no_robot' not found"):
        resolve_uri("package://no_robot/meshes/base.stl", urdf_dir)
