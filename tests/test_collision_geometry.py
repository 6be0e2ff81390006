"""Collision geometry: capsule fitting, distance kernels, the per-tick query, the pair list and
the cache, on real robots (Pinocchio, coal; no mocks)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, robot

from cartesio_cli.robot import RobotConfig, RobotModel
from cartesio_cli.robot.collision import CollisionQuery, Obstacle, capsule_model
from cartesio_cli.robot.collision import cache as collision_cache
from cartesio_cli.robot.collision import model as collision_model
from cartesio_cli.robot.collision.distance import capsule_capsule, capsule_plane, lengthen
from cartesio_cli.robot.collision.fitting import fit_capsule, link_geometry, pad_balls
from cartesio_cli.robot.collision.model import JointPlacements, random_configurations
from cartesio_cli.robot.contact_pads import contact_pads


def _coal_capsule(p0: np.ndarray, p1: np.ndarray, radius: float) -> tuple[coal.Capsule, object]:
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(np.eye(3)[int(np.argmin(np.abs(z)))], z)
    x /= np.linalg.norm(x)
    rotation = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(radius, length), coal.Transform3s(rotation, 0.5 * (p0 + p1))


def coal_distance(p0, p1, ra, q0, q1, rb) -> float:  # type: ignore[no-untyped-def]
    """The distance of two capsules computed by coal (independent of our kernels)."""
    a, ta = _coal_capsule(p0, p1, ra)
    b, tb = _coal_capsule(q0, q1, rb)
    return float(coal.distance(a, ta, b, tb, coal.DistanceRequest(), coal.DistanceResult()))


def test_capsule_distance_matches_coal_on_random_poses() -> None:
    rng = np.random.default_rng(7)
    n = 400
    p0, q0 = rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(-0.3, 0.3, (n, 3))
    p1 = p0 + rng.normal(scale=0.2, size=(n, 3))
    q1 = q0 + rng.normal(scale=0.2, size=(n, 3))
    q1[:40] = q0[:40] + (p1[:40] - p0[:40]) * rng.uniform(0.2, 2.0, (40, 1))  # parallel pairs
    p1[40:60] = p0[40:60]  # spheres (a zero-length segment)
    ra, rb = rng.uniform(0.01, 0.08, n), rng.uniform(0.01, 0.08, n)
    a = lengthen(np.stack([p0, p1], axis=1))
    b = lengthen(np.stack([q0, q1], axis=1))
    d, pa, pb, normal = capsule_capsule(a[:, 0], a[:, 1], ra, b[:, 0], b[:, 1], rb)
    expected = [coal_distance(a[k, 0], a[k, 1], ra[k], b[k, 0], b[k, 1], rb[k]) for k in range(n)]
    apart = np.array(expected) > 0  # coal's penetration depth is another quantity
    assert apart.sum() > 200
    assert np.allclose(d[apart], np.array(expected)[apart], atol=1e-6)
    # witness points: on the surfaces, along the normal, d apart
    assert np.allclose(pb - pa, d[:, None] * normal, atol=1e-9)
    assert np.allclose(np.linalg.norm(normal, axis=1), 1.0)


def test_capsule_plane_distance_and_witnesses() -> None:
    p0, p1 = np.array([[0.0, 0.0, 0.5]]), np.array([[0.3, 0.0, 0.2]])
    d, pa, pb, n = capsule_plane(p0, p1, np.array([0.05]), np.zeros((1, 3)), np.eye(3)[[2]])
    assert d == pytest.approx([0.15]) and np.allclose(n, [[0, 0, -1]])
    assert np.allclose(pa, [[0.3, 0, 0.15]]) and np.allclose(pb, [[0.3, 0, 0.0]])


@pytest.mark.parametrize("link", ["panda_link1", "panda_link5", "panda_hand", "panda_leftfinger"])
def test_a_fitted_capsule_encloses_its_geometry_tightly(link: str) -> None:
    config = RobotConfig.load(ROOT / "robots" / "panda.yaml")
    balls, source = link_geometry(config.urdf)[link]
    capsule = fit_capsule(balls)
    a, b = np.array(capsule.a), np.array(capsule.b)
    axis = b - a
    s = np.clip((balls.points - a) @ axis / max(axis @ axis, 1e-18), 0.0, 1.0)
    reach = np.linalg.norm(balls.points - (a + s[:, None] * axis), axis=1) + balls.radii
    assert source == "collision"
    assert reach.max() <= capsule.radius + 1e-9  # encloses every point
    assert reach.max() >= capsule.radius - 1e-6  # and touches one (no slack)


def test_the_capsules_enclose_the_contact_pads_mujoco_collides() -> None:
    g1 = robot("g1")
    capsules = capsule_model(g1)
    pads = contact_pads(g1.config.mujoco)
    assert pads  # the palm pads of robots/g1.yaml
    for pad in pads:
        balls = pad_balls(pad)  # the pad's corners, in its link's frame
        frame = g1.model.frames[g1.model.getFrameId(pad.link)]
        points = np.array([frame.placement.act(p) for p in balls.points])  # joint frame
        i = capsules.index[pad.link]
        a, b = capsules.local[i, 0, :3], capsules.local[i, 1, :3]
        axis = b - a
        s = np.clip((points - a) @ axis / max(axis @ axis, 1e-18), 0.0, 1.0)
        reach = np.linalg.norm(points - (a + s[:, None] * axis), axis=1) + balls.radii
        assert reach.max() <= capsules.radius[i] + 1e-9, pad.link
        assert capsules.sources[pad.link].endswith("pads")


def test_the_query_finds_what_brute_force_finds_as_the_robot_moves() -> None:
    centauro = robot("centauro")
    capsules = capsule_model(centauro)
    pairs = capsules.candidate_pairs()
    query = CollisionQuery(capsules, pairs, [], [], influence=0.08, max_pairs=1000)
    rng = np.random.default_rng(1)
    q = centauro.q_home.copy()
    i = np.array([p for p, _ in pairs])
    j = np.array([p for _, p in pairs])
    for step in range(150):
        q = pin.integrate(centauro.model, q, rng.normal(scale=0.004, size=centauro.nv))
        centauro.update(q)
        active = query.update()
        seg = capsules.segments(capsules.placements.blocks())
        d, _, _, _ = capsule_capsule(
            seg[i, 0], seg[i, 1], capsules.radius[i], seg[j, 0], seg[j, 1], capsules.radius[j]
        )
        near = np.sort(d[d < 0.08])
        assert active.count == near.size, step
        assert np.allclose(np.sort(active.distance[: active.count]), near, atol=1e-9), step
    assert 1 < query.rebuilds < 75  # the Verlet list was reused between rebuilds


def test_joint_placements_are_a_view_of_pinocchio_memory() -> None:
    panda = robot("panda")
    placements = JointPlacements(panda.model, panda.data)
    assert placements.zero_copy
    panda.update(pin.randomConfiguration(panda.model))
    blocks = placements.blocks()
    for joint in range(panda.model.njoints):
        assert np.array_equal(blocks[joint, :3], panda.data.oMi[joint].rotation.T)
        assert np.array_equal(blocks[joint, 3], panda.data.oMi[joint].translation)


def test_default_pairs_exclude_adjacent_links_one_body_and_the_srdf_pairs() -> None:
    for name in ("panda", "centauro"):
        model = robot(name)
        capsules = capsule_model(model)
        chosen = {frozenset((capsules.links[i], capsules.links[j])) for i, j in
                  capsules.default_pairs(0.05)}  # fmt: skip
        frames = {f.name: f for f in model.model.frames}
        for link in capsules.links:  # every URDF parent/child link pair is left out
            parent_joint = frames[link].parentJoint
            for other in capsules.links:
                other_joint = frames[other].parentJoint
                adjacent = (
                    parent_joint == other_joint
                    or model.model.parents[parent_joint] == other_joint
                    or model.model.parents[other_joint] == parent_joint
                )
                if adjacent:
                    assert frozenset((link, other)) not in chosen, (link, other)
        assert chosen, name
        if name == "panda":
            assert frozenset(("panda_hand", "panda_link4")) not in chosen  # SRDF: "Never"
            assert frozenset(("panda_hand", "panda_link2")) in chosen


def test_sampling_keeps_pairs_that_come_near_and_is_reproducible() -> None:
    panda = robot("panda")
    q = random_configurations(panda, 50, 0)
    assert np.array_equal(q, random_configurations(panda, 50, 0))
    inside = (q >= panda.q_lower - 1e-12) & (q <= panda.q_upper + 1e-12)
    assert inside.all()
    capsules = capsule_model(panda)
    minima = capsules.sampled_minima()
    assert minima["panda_hand|panda_link1"] < 0.05  # the hand can reach the shoulder


def _robot_file(tmp_path: Path) -> Path:
    config = RobotConfig.load(ROOT / "robots" / "panda.yaml")
    urdf = tmp_path / "panda.urdf"
    shutil.copy(config.urdf, urdf)
    srdf = tmp_path / "panda.srdf"
    shutil.copy(config.srdf, srdf)  # type: ignore[arg-type]
    text = (ROOT / "robots" / "panda.yaml").read_text()
    text = text.replace(config.urdf_uri, str(urdf)).replace(config.srdf_uri, str(srdf))
    path = tmp_path / "panda.yaml"
    path.write_text(text)
    return path


def test_capsules_are_fitted_once_and_refitted_when_the_urdf_changes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _robot_file(tmp_path)
    first = capsule_model(RobotModel(RobotConfig.load(path)))
    cache_file = tmp_path / "panda.collision.json"
    assert first.cache_file == cache_file and cache_file.is_file()

    def no_fitting(*_: object) -> None:
        raise AssertionError("fitted again")

    monkeypatch.setattr(collision_model, "fit_capsule", no_fitting)
    again = capsule_model(RobotModel(RobotConfig.load(path)))
    assert np.array_equal(again.local, first.local)
    monkeypatch.undo()
    urdf = tmp_path / "panda.urdf"
    urdf.write_text(urdf.read_text().replace('radius="0.0', 'radius="0.1').replace(
        "<robot", "<!-- changed -->\n<robot", 1))  # fmt: skip
    capsule_model(RobotModel(RobotConfig.load(path)))
    entries = json.loads(cache_file.read_text())["entries"]
    assert sum(key.startswith("capsules:") for key in entries) == 2


def test_an_unwritable_folder_caches_in_the_user_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _robot_file(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "user-cache"))
    monkeypatch.setattr(collision_cache, "_writable", lambda folder: folder != tmp_path)
    capsules = capsule_model(RobotModel(RobotConfig.load(path)))
    assert capsules.cache_file.parent == tmp_path / "user-cache" / "cartesio" / "collision"
    assert capsules.cache_file.is_file()


def test_environment_shapes_are_found_by_the_query() -> None:
    panda = robot("panda")
    capsules = capsule_model(panda)
    hand = capsules.index["panda_hand"]
    tcp = panda.frame_pose("panda_hand_tcp").translation
    obstacles = [
        Obstacle("ball", "sphere", (tcp[0], tcp[1] + 0.12, tcp[2]), radius=0.02),
        Obstacle("floor", "plane", (0.0, 0.0, tcp[2] - 0.1)),
        Obstacle("crate", "box", (tcp[0] + 0.1, tcp[1], tcp[2]), size=(0.05, 0.2, 0.2)),
    ]
    query = CollisionQuery(capsules, [], [hand], obstacles, influence=0.2, max_pairs=10)
    active = query.update()
    assert {b for _, b in active.names()} == {"ball", "floor", "crate"}
    for k in range(active.count):
        gap = active.point_b[k] - active.point_a[k]
        assert np.allclose(gap, active.distance[k] * active.normal[k], atol=1e-6)
