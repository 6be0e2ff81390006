"""RobotModel on real Pinocchio with the shipped robot files and a bare URDF/SRDF."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, robot

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot import RobotConfig, RobotModel
from cartesio_cli.robot.resources import resolve_uri


def test_centauro_floating_base_and_home_posture() -> None:
    r = robot("centauro")
    assert (r.nq, r.nv, len(r.joint_names)) == (46, 45, 39)
    assert r.dof_names[:6] == [f"VIRTUALJOINT_{i}" for i in range(1, 7)]
    assert r.dof_index("reference@v2") == 2
    # homing_nominal from the SRDF, and the wheels' contact points on z = 0.
    srdf_knee = r.srdf.group_states["homing_nominal"]["knee_pitch_1"]  # type: ignore[union-attr]
    assert r.q_home[r.model.joints[r.model.getJointId("knee_pitch_1")].idx_q] == srdf_knee
    r.update(r.q_home)
    heights = [r.frame_pose(f"contact_{i}").translation[2] for i in range(1, 5)]
    assert min(heights) == pytest.approx(0.0, abs=1e-12)


def test_wheels_are_continuous_and_limits_come_from_the_urdf() -> None:
    r = robot("centauro")
    wheel = r.dof_index("j_wheel_1")
    assert np.isinf(r.q_lower[wheel]) and np.isinf(r.q_upper[wheel])
    knee = r.dof_index("knee_pitch_1")
    joint = r.model.joints[r.model.getJointId("knee_pitch_1")]
    assert r.q_lower[knee] == r.model.lowerPositionLimit[joint.idx_q]
    assert r.v_max[knee] == r.model.velocityLimit[joint.idx_v]
    assert np.all(np.isinf(r.v_max[:6]))


def test_limit_overrides_and_excluded_joints(tmp_path) -> None:  # type: ignore[no-untyped-def]
    data = {
        "urdf": "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
        "exclude_joints": ["panda_finger_joint1", "panda_finger_joint2"],
        "position_limits": {"panda_joint1": [-1.0, 1.0]},
        "velocity_limits": 0.5,
    }
    r = RobotModel(RobotConfig.from_dict(data))
    assert r.nv == 7
    i = r.dof_index("panda_joint1")
    assert (r.q_lower[i], r.q_upper[i]) == (-1.0, 1.0)
    assert np.all(r.v_max == 0.5)


def test_relative_jacobian_matches_finite_differences() -> None:
    r = robot("centauro")
    rng = np.random.default_rng(0)
    q = r.integrate(r.q_home, rng.normal(size=r.nv) * 0.3, 1.0)
    v = rng.normal(size=r.nv)
    distal, base = r.frame_id("arm1_8"), r.frame_id("torso_2")
    r.update(q)
    jac = r.jacobian(distal, base)
    before = r.pose(distal, base)
    h = 1e-7
    r.update(r.integrate(q, v, h))
    after = r.pose(distal, base)
    twist = np.r_[
        (after.translation - before.translation) / h,
        before.rotation @ pin.log3(before.rotation.T @ after.rotation) / h,
    ]
    np.testing.assert_allclose(jac @ v, twist, atol=1e-5)


def test_bare_urdf_and_srdf_talos() -> None:
    base = "package://example-robot-data/robots/talos_data"
    config = RobotConfig.from_dict(
        {
            "urdf": f"{base}/robots/talos_reduced.urdf",
            "srdf": f"{base}/srdf/talos.srdf",
            "floating_base": True,
            "home": "half_sitting",
        }
    )
    r = RobotModel(config)
    assert r.floating_base and r.has_frame("left_sole_link")
    assert r.q_home[r.dof_index("leg_left_4_joint") + 1] > 0.5  # knees bent (half sitting)


def test_g1_ships_its_own_srdf_with_a_home_state() -> None:
    r = robot("g1")
    assert len(r.joint_names) == 29
    r.update(r.q_home)
    for foot in ("left_ankle_roll_link", "right_ankle_roll_link"):
        np.testing.assert_allclose(r.frame_pose(foot).rotation, np.eye(3), atol=1e-6)


def test_unknown_names_get_close_matches() -> None:
    r = robot("panda")
    with pytest.raises(CartesioError, match="did you mean 'panda_hand_tcp'"):
        r.frame_id("panda_hand_tpc")
    with pytest.raises(CartesioError, match="panda_joint4"):
        r.dof_index("panda_joint44")


def test_package_uri_resolution_errors_name_the_package() -> None:
    assert resolve_uri("package://example-robot-data/robots/panda_description").is_dir()
    with pytest.raises(CartesioError, match="package 'no_such_pkg' not found"):
        resolve_uri("package://no_such_pkg/x.urdf")
    with pytest.raises(CartesioError, match="file not found"):
        RobotConfig.from_dict({"urdf": str(ROOT / "missing.urdf")})


def test_extra_frames_put_g1_soles_on_the_floor() -> None:
    r = robot("g1")
    r.update(r.q_home)
    for side in ("left", "right"):
        sole = r.frame_pose(f"{side}_sole")
        ankle = r.frame_pose(f"{side}_ankle_roll_link")
        assert sole.translation[2] == pytest.approx(0.0, abs=1e-9)  # ground_frames
        np.testing.assert_allclose(ankle.actInv(sole).translation, [0.0, 0.0, -0.035], atol=1e-12)
        # An added frame moves as a point of its parent link: v_sole = v_ankle + ω × r.
        j_sole = r.jacobian(r.frame_id(f"{side}_sole"), -1)
        j_ankle = r.jacobian(r.frame_id(f"{side}_ankle_roll_link"), -1)
        lever = sole.translation - ankle.translation
        np.testing.assert_allclose(
            j_sole[:3], j_ankle[:3] - np.cross(lever, j_ankle[3:].T).T, atol=1e-12
        )
        np.testing.assert_allclose(j_sole[3:], j_ankle[3:], atol=1e-12)


def _g1_with_frames(tmp_path, frames: dict) -> RobotModel:  # type: ignore[no-untyped-def, type-arg]
    data = yaml.safe_load((ROOT / "robots" / "g1.yaml").read_text())
    data["srdf"] = str(ROOT / "robots" / "g1.srdf")
    path = tmp_path / "g1.yaml"
    path.write_text(
        yaml.safe_dump({**data, "frames": frames, "ground_frames": []}, sort_keys=False)
    )
    return RobotModel(RobotConfig.load(path))


def test_extra_frames_compose_with_their_parent_and_may_chain(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # `tip` is listed before the frame it hangs from; the rubber hand's own frame placement
    # (on its wrist joint) is not the identity, and the rotation must apply before the offset.
    frames = {
        "tip": {"parent": "palm_centre", "xyz": [0.05, 0.0, 0.0]},
        "palm_centre": {
            "parent": "left_rubber_hand",
            "xyz": [0.06, -0.04, 0.01],
            "rpy": [0.3, -0.2, 1.1],
        },
    }
    r = _g1_with_frames(tmp_path, frames)
    r.update(r.q_home)
    hand = r.frame_pose("left_rubber_hand")
    local = pin.SE3(pin.rpy.rpyToMatrix(np.array([0.3, -0.2, 1.1])), np.array([0.06, -0.04, 0.01]))
    palm = r.frame_pose("palm_centre")
    assert palm.isApprox(hand * local, 1e-12)
    tip = r.frame_pose("tip")
    np.testing.assert_allclose(tip.translation, palm.act(np.array([0.05, 0.0, 0.0])), atol=1e-12)


def test_extra_frame_errors_name_the_frame(tmp_path) -> None:  # type: ignore[no-untyped-def]
    for frames, message in (
        (
            {"toe": {"parent": "left_ankle_rol_link"}},
            r"key 'frames.toe'.*unknown parent link 'left_ankle_rol_link'.*left_ankle_roll_link",
        ),
        ({"toe": {"xyz": [0, 0, 0]}}, "frames.toe"),
        ({"toe": {"parent": "pelvis", "xyz": [0, 0]}}, "xyz: expected 3 numbers"),
        ({"pelvis": {"parent": "torso_link"}}, r"frames.pelvis.*frame 'pelvis' already exists"),
        ({"a": {"parent": "b"}, "b": {"parent": "a"}}, r"frames \['a', 'b'\] hang from each other"),
    ):
        with pytest.raises(CartesioError, match=message):
            _g1_with_frames(tmp_path, frames)
