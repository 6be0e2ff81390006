"""Build a MuJoCo simulation scene from a robot URDF, its options and the scene objects.

The URDF is loaded with :class:`mujoco.MjSpec` (mesh URIs resolved by
:func:`cartesio_cli.robot.resources.resolve_uri`, ``fusestatic="false"`` so that frames
joined by fixed joints such as ``arm1_8`` survive as bodies), then edited programmatically:
free joint, actuators, collision simplification, sensors, ground, light and scene objects.
The result is a compiled :class:`mujoco.MjModel` holding a ``home`` keyframe (``qpos`` and
``ctrl``) with the robot standing on the floor (:mod:`cartesio_cli.backends.mujoco_home`).
The options come from :mod:`cartesio_cli.backends.mujoco_options`, the objects from
:mod:`cartesio_cli.stack.scene`.

Conventions
-----------
* The free joint added to floating-base robots is called
  :data:`~cartesio_cli.backends.mujoco_home.FREE_JOINT_NAME`; its ``qpos`` is
  ``[x, y, z, qw, qx, qy, qz]`` (w-first, unlike Pinocchio). Joint order can differ from
  Pinocchio: always map by name with :func:`~cartesio_cli.backends.mujoco_home.joint_address_map`.
* One actuator per actuated joint, named like the joint: position actuators (``ctrl`` = joint
  target, ``ctrlrange`` = joint limits) and velocity actuators on wheel joints (``ctrl`` = wheel
  speed in rad/s).
* Sensors: ``<link>_force`` / ``<link>_torque`` for every foot / wrist sensor link, at site
  ``<link>_ft_site`` (link origin, link frame). MuJoCo convention: the wrench the parent link
  exerts on the link's subtree, so a foot in stance reads about ``-m g / 2`` along z.
  IMU: ``imu_gyro`` (rad/s), ``imu_acc`` (m/s^2, +g at rest) and ``imu_quat`` (w-first,
  world orientation) at site ``imu_site``.
* Contact bits: world and objects use ``contype=1, conaffinity=3``; robot geoms use
  ``contype=2`` and ``conaffinity=1`` (no self-collision) or ``3`` (self-collision).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from cartesio_cli.backends import mujoco_options
from cartesio_cli.backends.mujoco_home import (
    FREE_JOINT_NAME,
    HIDDEN_COLLISION_GROUP,
    HOME_KEY,
    VISUAL_GROUP,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    place_home,
)
from cartesio_cli.backends.mujoco_obstacles import add_obstacle_slots
from cartesio_cli.backends.mujoco_options import MujocoOptions
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.stack import scene as _scene
from cartesio_cli.stack.scene import SceneObject

__all__ = ["build_scene", "sensor_names"]

ROBOT_CONTYPE = 2
MESH_EXTENSIONS = (".stl", ".obj", ".msh")

# MuJoCo enums of the option names (mjGEOM_BOX, mjCONE_ELLIPTIC, mjINT_RK4, ...)
PRIMITIVE_SHAPES = {
    n: getattr(mujoco.mjtGeom, f"mjGEOM_{n.upper()}") for n in mujoco_options.PRIMITIVE_SHAPES
}
CONES = {n: getattr(mujoco.mjtCone, f"mjCONE_{n.upper()}") for n in mujoco_options.CONES}
INTEGRATORS = {
    n: getattr(mujoco.mjtIntegrator, f"mjINT_{n.upper()}") for n in mujoco_options.INTEGRATORS
}


# --------------------------------------------------------------------------- URDF loading


def _prepare_urdf(urdf_path: Path, visual_meshes: bool) -> tuple[str, ET.Element]:
    """Drop unloadable visuals, resolve mesh paths and force the MuJoCo compiler flags."""
    root = ET.parse(urdf_path).getroot()
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            visual_mesh = visual.find("geometry/mesh")
            filename = "" if visual_mesh is None else visual_mesh.get("filename", "")
            bad = visual_mesh is not None and not filename.lower().endswith(MESH_EXTENSIONS)
            if not visual_meshes or bad:
                link.remove(visual)
    for mesh in root.iter("mesh"):  # after the filter: a dropped visual need not exist
        if "filename" in mesh.attrib:
            mesh.set("filename", str(resolve_uri(mesh.attrib["filename"], urdf_path.parent)))
    mj = root.find("mujoco")
    if mj is None:
        mj = ET.Element("mujoco")
        root.insert(0, mj)
    compiler = mj.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(mj, "compiler")
    compiler.set("fusestatic", "false")
    # visuals were filtered above: keep contype=0 geoms (discardvisual would delete them)
    compiler.set("discardvisual", "false")
    return ET.tostring(root, encoding="unicode"), root


def _urdf_velocity_limits(root: ET.Element) -> dict[str, float]:
    limits: dict[str, float] = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and float(limit.get("velocity", "0")) > 0:
            limits[joint.get("name", "")] = float(limit.get("velocity", "0"))
    return limits


# --------------------------------------------------------------------------- spec editing


def _is_actuated(joint: Any) -> bool:
    return joint.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


def _is_limited(joint: Any) -> bool:
    """Joint limit status, resolving ``limited="auto"`` like the compiler (autolimits)."""
    if joint.limited == mujoco.mjtLimited.mjLIMITED_AUTO:
        return bool(joint.range[0] < joint.range[1])
    return bool(joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE)


def _configure_joints(spec: Any, options: MujocoOptions, velocity: dict[str, float]) -> None:
    """Armature/damping on joints, one position or velocity actuator per actuated joint."""
    for joint in spec.joints:
        if not _is_actuated(joint):
            continue
        gains = options.gains_for(joint.name)
        armature = options.armature if gains.armature is None else gains.armature
        joint.armature = max(float(joint.armature), armature)
        damping = np.array(joint.damping, dtype=float).reshape(-1)  # MuJoCo 4: polynomial
        damping[0] = options.joint_damping if gains.damping is None else gains.damping
        joint.damping = damping if damping.size > 1 else float(damping[0])
        act = spec.add_actuator(name=joint.name, target=joint.name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        if options.is_wheel(joint.name):
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.set_to_velocity(kv=options.wheel_kv)
            vmax = velocity.get(joint.name)
            if vmax is not None:
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                act.ctrlrange = [-vmax, vmax]
        else:
            act.set_to_position(kp=gains.kp, kv=gains.kv)
            if _is_limited(joint):
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                act.ctrlrange = list(joint.range)


def _add_gravity_compensation(spec: Any) -> None:
    """Compensate the weight of every robot body through the joint actuators."""
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for joint in spec.joints:
        if _is_actuated(joint):
            joint.actgravcomp = True


def _robot_conaffinity(options: MujocoOptions) -> int:
    return WORLD_CONTYPE | (ROBOT_CONTYPE if options.collision.self_collision else 0)


def _set_contact(geom: Any, options: MujocoOptions, visual_group: bool) -> None:
    geom.contype = ROBOT_CONTYPE
    geom.conaffinity = _robot_conaffinity(options)
    geom.friction = list(options.contact.friction)
    geom.solref = list(options.contact.solref)
    geom.solimp = list(options.contact.solimp)
    geom.condim = options.contact.condim
    if visual_group:
        geom.group = HIDDEN_COLLISION_GROUP


def _make_visual_only(geom: Any, options: MujocoOptions) -> None:
    geom.contype = 0
    geom.conaffinity = 0
    geom.group = HIDDEN_COLLISION_GROUP if options.visual_meshes else VISUAL_GROUP


def _add_primitive(body: Any, geom: Any, options: MujocoOptions) -> None:
    prim = body.add_geom(
        name=f"{geom.name}_prim" if geom.name else "",
        type=PRIMITIVE_SHAPES[options.collision.primitive_shape],
        meshname=geom.meshname,
        pos=list(geom.pos),
        quat=list(geom.quat),
        rgba=[0.5, 0.5, 0.9, 0.4],
    )
    _set_contact(prim, options, visual_group=True)
    _make_visual_only(geom, options)


def _simplify_collisions(spec: Any, options: MujocoOptions) -> None:
    """Apply the per-link collision mode to every robot collision geom."""
    collision_geoms = [g for g in spec.geoms if g.contype != 0 or g.conaffinity != 0]
    for geom in collision_geoms:
        body = geom.parent
        mode = options.collision.mode_for(body.name)
        if mode == "none":
            _make_visual_only(geom, options)
        elif mode == "primitive" and geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            _add_primitive(body, geom, options)
        else:
            _set_contact(geom, options, visual_group=options.visual_meshes)


def _add_contact_pads(spec: Any, options: MujocoOptions) -> None:
    """Add the ``contact_pads`` geoms (robot collision geoms, drawn translucent green)."""
    for i, pad in enumerate(options.contact_pads):
        body = _require_body(spec, pad.link, f"contact_pads[{i}].link")
        geom = body.add_geom(
            name=f"{pad.link}_pad{i}",
            type=PRIMITIVE_SHAPES[pad.shape],
            size=[*pad.size, *[0.0] * (3 - len(pad.size))],
            pos=list(pad.pos),
            quat=list(pad.quat),
            rgba=[0.3, 0.8, 0.4, 0.6],
        )
        _set_contact(geom, options, visual_group=False)
        if pad.friction is not None:
            geom.friction = [pad.friction, *options.contact.friction[1:]]


def _quat_z_to(axis: Sequence[float]) -> list[float]:
    """Shortest rotation (w-first) taking +z onto ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    w = 1.0 + a[2]
    if w < 1e-9:
        return [0.0, 1.0, 0.0, 0.0]
    q = np.array([w, -a[1], a[0], 0.0])
    return list(q / np.linalg.norm(q))


def _add_wheel_cylinders(spec: Any, options: MujocoOptions) -> None:
    """Replace the collision geoms of wheel links by a cylinder along the wheel axis."""
    if options.wheel_radius is None:
        return
    for joint in spec.joints:
        if not (_is_actuated(joint) and options.is_wheel(joint.name)):
            continue
        body = joint.parent
        for geom in [g for g in body.geoms if g.contype != 0 or g.conaffinity != 0]:
            spec.delete(geom)
        wheel = body.add_geom(
            name=f"{body.name}_wheel",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[options.wheel_radius, options.wheel_width / 2, 0.0],
            pos=list(joint.pos),
            quat=_quat_z_to(joint.axis),
            rgba=[0.15, 0.15, 0.15, 1.0],
        )
        _set_contact(wheel, options, visual_group=options.visual_meshes)


def _require_body(spec: Any, link: str, key: str) -> Any:
    body = spec.body(link)
    if body is None:
        raise ValueError(f"mujoco.{key}: link '{link}' is not a body of the model")
    return body


def _add_site(spec: Any, link: str, key: str, name: str) -> str:
    _require_body(spec, link, key).add_site(name=name, size=[0.01, 0.01, 0.01], group=4)
    return name


def _add_sensor(spec: Any, name: str, kind: Any, site: str) -> None:
    spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)


def _add_sensors(spec: Any, options: MujocoOptions) -> None:
    """Force/torque sensors at foot and wrist links, IMU (gyro, accelerometer, quaternion)."""
    sensors = mujoco.mjtSensor
    for key, links in (
        ("foot_sensors", options.foot_sensors),
        ("wrist_sensors", options.wrist_sensors),
    ):
        for link in links:
            site = _add_site(spec, link, key, f"{link}_ft_site")
            _add_sensor(spec, f"{link}_force", sensors.mjSENS_FORCE, site)
            _add_sensor(spec, f"{link}_torque", sensors.mjSENS_TORQUE, site)
    if options.imu_link is not None:
        site = _add_site(spec, options.imu_link, "imu_link", "imu_site")
        _add_sensor(spec, "imu_gyro", sensors.mjSENS_GYRO, site)
        _add_sensor(spec, "imu_acc", sensors.mjSENS_ACCELEROMETER, site)
        _add_sensor(spec, "imu_quat", sensors.mjSENS_FRAMEQUAT, site)


def sensor_names(options: MujocoOptions) -> list[str]:
    """Names of the sensors :func:`build_scene` creates for ``options``, in model order."""
    names = [
        f"{link}_{kind}"
        for link in (*options.foot_sensors, *options.wrist_sensors)
        for kind in ("force", "torque")
    ]
    if options.imu_link is not None:
        names += ["imu_gyro", "imu_acc", "imu_quat"]
    return names


def _add_world(spec: Any, options: MujocoOptions) -> None:
    """Checkered ground plane, a directional light, no skybox."""
    spec.add_texture(
        name="floor_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=[0.32, 0.34, 0.36],
        rgb2=[0.42, 0.44, 0.46],
    )
    material = spec.add_material(name="floor_mat", texrepeat=[1.0, 1.0], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_tex"
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        material="floor_mat",
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        friction=list(options.contact.friction),
        solref=list(options.contact.solref),
        solimp=list(options.contact.solimp),
        condim=options.contact.condim,
    )
    spec.worldbody.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[0.0, 0.0, 5.0],
        dir=[0.3, 0.2, -1.0],
        diffuse=[0.7, 0.7, 0.7],
        castshadow=False,
    )
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]


def _object_geom(body: Any, obj: SceneObject, options: MujocoOptions, **kw: Any) -> None:
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        rgba=list(obj.rgba),
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        friction=[obj.friction, *options.contact.friction[1:]],
        solref=list(options.contact.solref),
        solimp=list(options.contact.solimp),
        condim=options.contact.condim,
        **kw,
    )


def _add_table(body: Any, obj: SceneObject, options: MujocoOptions) -> None:
    length, width, height = obj.size
    top = min(0.04, height / 4)
    leg = min(0.05, length / 4, width / 4)
    _object_geom(
        body,
        obj,
        options,
        name=f"{obj.name}_top",
        size=[length / 2, width / 2, top / 2],
        pos=[0.0, 0.0, height - top / 2],
        mass=0.6 * obj.mass,
    )
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        _object_geom(
            body,
            obj,
            options,
            name=f"{obj.name}_leg{i}",
            size=[leg / 2, leg / 2, (height - top) / 2],
            pos=[sx * (length - leg) / 2, sy * (width - leg) / 2, (height - top) / 2],
            mass=0.1 * obj.mass,
        )


def _add_objects(spec: Any, objects: Sequence[SceneObject], options: MujocoOptions) -> None:
    for obj in objects:
        body = spec.worldbody.add_body(name=obj.name, pos=list(obj.pos), quat=list(obj.quat))
        if not obj.fixed:
            body.add_freejoint(name=obj.name)
        if obj.kind == "table":
            _add_table(body, obj, options)
        else:
            half = [s / 2 for s in obj.size]
            _object_geom(body, obj, options, name=f"{obj.name}_geom", size=half, mass=obj.mass)


def _spec_nq(spec: Any) -> int:
    sizes = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}
    return sum(sizes.get(j.type, 1) for j in spec.joints)


# --------------------------------------------------------------------------- public API


def build_scene(
    urdf_path: Path,
    floating_base: bool,
    home: Mapping[str, float],
    options: MujocoOptions,
    objects: Sequence[SceneObject] = (),
    base_height: float | None = None,
) -> Any:
    """Compile a MuJoCo model of the robot in ``urdf_path`` standing at ``home`` on a floor.

    ``home`` maps joint names to positions (missing joints stay at 0). For floating-base
    robots a free joint :data:`FREE_JOINT_NAME` is added at the root link and the base is
    lifted so that the lowest collision point touches the floor, unless ``base_height`` (root
    link z) is given; for fixed-base robots ``base_height`` lifts the root link. The returned
    :class:`mujoco.MjModel` has a ``home`` keyframe (qpos + ctrl); ``qpos0`` holds the base pose.
    """
    urdf_path = Path(urdf_path)
    xml, urdf = _prepare_urdf(urdf_path, options.visual_meshes)
    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.fitaabb = True
    spec.option.timestep = options.timestep
    spec.option.integrator = INTEGRATORS[options.integrator]
    spec.option.cone = CONES[options.cone]
    spec.option.impratio = options.impratio
    root = spec.worldbody.first_body()
    if root is None:
        raise ValueError(f"{urdf_path}: no link attached to the world")
    if floating_base:
        root.add_freejoint(name=FREE_JOINT_NAME)
    elif base_height is not None:
        root.pos = [root.pos[0], root.pos[1], base_height]
    _check_patterns(spec, options)
    _configure_joints(spec, options, _urdf_velocity_limits(urdf))
    if options.gravity_compensation:
        _add_gravity_compensation(spec)
    _simplify_collisions(spec, options)
    _add_wheel_cylinders(spec, options)
    _add_contact_pads(spec, options)
    _add_sensors(spec, options)
    _add_world(spec, options)
    _add_objects(spec, objects, options)
    add_obstacle_slots(spec, options)
    spec.add_key(name=HOME_KEY, qpos=[0.0] * _spec_nq(spec), ctrl=[0.0] * len(spec.actuators))
    model = spec.compile()
    place_home(model, home, floating_base, base_height)
    return model


def _check_patterns(spec: Any, options: MujocoOptions) -> None:
    """Every wheel / gain pattern must match at least one actuated joint."""
    names = [j.name for j in spec.joints if _is_actuated(j)]
    groups = [("wheel_joints", p) for p in options.wheel_joints] + [
        (f"gains[{i}].joints", p) for i, g in enumerate(options.gains) for p in g.joints
    ]
    for key, pattern in groups:
        if not any(re.fullmatch(pattern, n) for n in names):
            raise ValueError(f"mujoco.{key}: '{pattern}' matches no actuated joint")


# moved to cartesio_cli.stack.scene; remove once importers are updated (SceneObject, imported
# above for the objects, is re-exported for them too)
def scene_objects_from_list(lst: Sequence[object] | None) -> list[SceneObject]:
    """:func:`cartesio_cli.stack.scene.scene_objects_from_list`, raising ValueError as before."""
    try:
        return _scene.scene_objects_from_list(lst)
    except CartesioError as exc:
        raise ValueError(exc.format()) from None
