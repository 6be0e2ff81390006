"""Build a MuJoCo simulation scene from a robot URDF and the ``mujoco:`` YAML section.

The URDF is loaded with :class:`mujoco.MjSpec` (``package://`` URIs resolved to absolute paths,
``fusestatic="false"`` so that frames joined by fixed joints such as ``arm1_8`` survive as
bodies), then edited programmatically: free joint, actuators, collision simplification,
sensors, ground, light and scene objects. The result is a compiled :class:`mujoco.MjModel`
holding a ``home`` keyframe (``qpos`` and ``ctrl``) with the robot standing on the floor.

Conventions
-----------
* The free joint added to floating-base robots is called :data:`FREE_JOINT_NAME`; its ``qpos``
  is ``[x, y, z, qw, qx, qy, qz]`` (w-first, unlike Pinocchio). Joint order can differ from
  Pinocchio: always map by name with :func:`joint_address_map`.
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

import importlib.metadata
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from cartesio_cli.validation import quote

__all__ = [
    "FREE_JOINT_NAME",
    "HOME_KEY",
    "CollisionOptions",
    "CollisionRule",
    "ContactPad",
    "ContactParams",
    "GainGroup",
    "MujocoOptions",
    "SceneObject",
    "build_scene",
    "home_ctrl",
    "home_state",
    "joint_address_map",
    "resolve_package_uri",
    "scene_objects_from_list",
    "sensor_names",
]

FREE_JOINT_NAME = "floating_base"
"""Name of the free joint added at the root link of floating-base robots."""

HOME_KEY = "home"
"""Name of the keyframe holding the home posture (qpos) and the matching ctrl."""

WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
ROBOT_CONTYPE = 2
VISUAL_GROUP, HIDDEN_COLLISION_GROUP = 1, 3

COLLISION_MODES = ("mesh", "primitive", "none")
PRIMITIVE_SHAPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
}
PAD_SIZES = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2}  # MuJoCo size terms per shape
CONES = {
    "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
    "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
}
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
MESH_EXTENSIONS = (".stl", ".obj", ".msh")
ERD_ROBOTS_PREFIX = "cmeel.prefix/share/example-robot-data/robots/"


# --------------------------------------------------------------------------- validation helpers


def _fail(key: str, expected: str, value: object) -> ValueError:
    return ValueError(f"mujoco option '{key}': expected {expected}, got {quote(value)}")


def _as_float(key: str, value: object, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(key, "a number", value)
    if positive and value <= 0:
        raise _fail(key, "a positive number", value)
    if value < 0:
        raise _fail(key, "a non-negative number", value)
    return float(value)


def _as_bool(key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _fail(key, "a boolean", value)
    return value


def _as_str(key: str, value: object) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(key, "a non-empty string", value)
    return value


def _as_choice(key: str, value: object, choices: Iterable[str]) -> str:
    options = tuple(choices)
    if value not in options:
        raise _fail(key, "one of " + "|".join(options), value)
    return str(value)


def _as_str_list(key: str, value: object) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) and v for v in value):
        raise _fail(key, "a list of names / regular expressions", value)
    for pattern in value:
        try:
            re.compile(pattern)
        except re.error as exc:
            raise _fail(key, "valid regular expressions", pattern) from exc
    return tuple(value)


def _as_vector(key: str, value: object, sizes: Sequence[int]) -> tuple[float, ...]:
    expected = " or ".join(str(n) for n in sizes)
    if not isinstance(value, list | tuple) or len(value) not in sizes:
        raise _fail(key, f"a list of {expected} numbers", value)
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in value):
        raise _fail(key, f"a list of {expected} numbers", value)
    return tuple(float(v) for v in value)


def _as_mapping(key: str, value: object, allowed: Iterable[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(key, "a mapping", value)
    allowed_keys = set(allowed)
    for name in value:
        if name not in allowed_keys:
            raise ValueError(
                f"unknown mujoco option '{key}.{name}' (allowed: {', '.join(sorted(allowed_keys))})"
            )
    return value


def _matches(patterns: Iterable[str], name: str) -> bool:
    return any(re.fullmatch(pattern, name) for pattern in patterns)


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class GainGroup:
    """Position-actuator gains for the joints whose name fully matches one of ``joints``.

    ``kp`` [Nm/rad or N/m] is the stiffness and ``kv`` [Nms/rad] the actuator damping.
    ``armature`` and ``damping`` (joint properties), if given, override the global values.
    """

    joints: tuple[str, ...] = (".*",)
    kp: float = 100.0
    kv: float = 5.0
    armature: float | None = None
    damping: float | None = None

    @classmethod
    def from_dict(cls, d: object, key: str, need_joints: bool = True) -> GainGroup:
        """Parse ``{joints: [...], kp: .., kv: .., armature: .., damping: ..}``."""
        allowed = ("joints", "kp", "kv", "armature", "damping")
        m = _as_mapping(key, d, allowed if need_joints else allowed[1:])
        if need_joints and "joints" not in m:
            raise ValueError(f"mujoco option '{key}.joints' is required")
        base = cls()
        return cls(
            joints=_as_str_list(f"{key}.joints", m["joints"]) if need_joints else (".*",),
            kp=_as_float(f"{key}.kp", m.get("kp", base.kp)),
            kv=_as_float(f"{key}.kv", m.get("kv", base.kv)),
            armature=None if "armature" not in m else _as_float(f"{key}.armature", m["armature"]),
            damping=None if "damping" not in m else _as_float(f"{key}.damping", m["damping"]),
        )


@dataclass(frozen=True)
class ContactParams:
    """Contact parameters applied to robot collision geoms, the floor and scene objects.

    ``friction`` is MuJoCo's ``[sliding, torsional, rolling]``, ``solref``/``solimp`` follow
    MuJoCo semantics, ``condim`` is 1, 3, 4 or 6.
    """

    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    condim: int = 3

    @classmethod
    def from_dict(cls, d: object) -> ContactParams:
        """Parse the ``contact:`` mapping (a scalar ``friction`` sets the sliding term only)."""
        m = _as_mapping("contact", d, ("friction", "solref", "solimp", "condim"))
        base = cls()
        friction = base.friction
        if "friction" in m:
            raw = m["friction"]
            if isinstance(raw, int | float) and not isinstance(raw, bool):
                friction = (_as_float("contact.friction", raw), friction[1], friction[2])
            else:
                f = _as_vector("contact.friction", raw, (3,))
                friction = (f[0], f[1], f[2])
        solref = base.solref
        if "solref" in m:
            s = _as_vector("contact.solref", m["solref"], (2,))
            solref = (s[0], s[1])
        solimp = base.solimp
        if "solimp" in m:
            # MuJoCo's solimp has 5 terms; 3 given keep its defaults for midpoint and power
            solimp = (*_as_vector("contact.solimp", m["solimp"], (3, 5)), 0.5, 2.0)[:5]
        condim = m.get("condim", base.condim)
        if condim not in (1, 3, 4, 6) or isinstance(condim, bool):
            raise _fail("contact.condim", "1, 3, 4 or 6", condim)
        return cls(friction=friction, solref=solref, solimp=solimp, condim=int(condim))


@dataclass(frozen=True)
class CollisionRule:
    """Collision mode (``mesh``, ``primitive`` or ``none``) for links matching ``links``."""

    links: tuple[str, ...]
    mode: str

    @classmethod
    def from_dict(cls, d: object, key: str) -> CollisionRule:
        """Parse ``{links: [...], mode: mesh|primitive|none}``."""
        m = _as_mapping(key, d, ("links", "mode"))
        if "links" not in m or "mode" not in m:
            raise ValueError(f"mujoco option '{key}' needs 'links' and 'mode'")
        return cls(
            links=_as_str_list(f"{key}.links", m["links"]),
            mode=_as_choice(f"{key}.mode", m["mode"], COLLISION_MODES),
        )


@dataclass(frozen=True)
class CollisionOptions:
    """Per-link collision simplification.

    Modes: ``mesh`` keeps the URDF collision geometry, ``primitive`` replaces every collision
    mesh by a fitted ``primitive_shape`` (the mesh stays as a visual), ``none`` disables
    collisions for the link. ``links`` rules are tried in order (first match wins), then
    ``default`` applies. ``self_collision: false`` keeps robot-vs-world contacts only.
    """

    default: str = "mesh"
    links: tuple[CollisionRule, ...] = ()
    self_collision: bool = True
    primitive_shape: str = "box"

    @classmethod
    def from_value(cls, value: object) -> CollisionOptions:
        """Parse either a mode string or a mapping ``{default, links, self_collision, ...}``."""
        if isinstance(value, str):
            return cls(default=_as_choice("collision", value, COLLISION_MODES))
        keys = ("default", "links", "self_collision", "primitive_shape")
        m = _as_mapping("collision", value, keys)
        rules = m.get("links", [])
        if not isinstance(rules, list):
            raise _fail("collision.links", "a list of {links, mode}", rules)
        base = cls()
        return cls(
            default=_as_choice("collision.default", m.get("default", "mesh"), COLLISION_MODES),
            links=tuple(
                CollisionRule.from_dict(r, f"collision.links[{i}]") for i, r in enumerate(rules)
            ),
            self_collision=_as_bool(
                "collision.self_collision", m.get("self_collision", base.self_collision)
            ),
            primitive_shape=_as_choice(
                "collision.primitive_shape",
                m.get("primitive_shape", base.primitive_shape),
                PRIMITIVE_SHAPES,
            ),
        )

    def mode_for(self, link: str) -> str:
        """Collision mode for ``link`` (first matching rule, else ``default``)."""
        for rule in self.links:
            if _matches(rule.links, link):
                return rule.mode
        return self.default


@dataclass(frozen=True)
class ContactPad:
    """A primitive collision geom added to a link, e.g. a palm pad on a hand without one.

    ``size`` follows MuJoCo (half extents for a box, radius [and half length] for spheres,
    capsules and cylinders); ``pos``/``rpy`` place it in the link frame. ``friction`` (the
    sliding coefficient) overrides ``contact.friction[0]`` for this pad.
    """

    link: str
    shape: str = "box"
    size: tuple[float, ...] = (0.01, 0.01, 0.01)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    friction: float | None = None

    @classmethod
    def from_dict(cls, d: object, key: str) -> ContactPad:
        """Parse ``{link, shape: box|sphere|capsule|cylinder, size, pos, rpy, friction}``."""
        m = _as_mapping(key, d, ("link", "shape", "size", "pos", "rpy", "friction"))
        if "link" not in m or "size" not in m:
            raise ValueError(f"mujoco option '{key}' needs 'link' and 'size'")
        shape = _as_choice(f"{key}.shape", m.get("shape", "box"), PAD_SIZES)
        sizes = PAD_SIZES[shape]
        size = _as_vector(f"{key}.size", m["size"], (sizes,))
        if min(size) <= 0:
            raise _fail(f"{key}.size", "positive sizes", m["size"])
        pos = _as_vector(f"{key}.pos", m.get("pos", [0.0, 0.0, 0.0]), (3,))
        rpy = _as_vector(f"{key}.rpy", m.get("rpy", [0.0, 0.0, 0.0]), (3,))
        friction = m.get("friction")
        return cls(
            link=_as_str(f"{key}.link", m["link"]),
            shape=shape,
            size=size,
            pos=(pos[0], pos[1], pos[2]),
            quat=_rpy_to_quat(rpy[0], rpy[1], rpy[2]),
            friction=None if friction is None else _as_float(f"{key}.friction", friction),
        )


@dataclass(frozen=True)
class MujocoOptions:
    """Simulation options, read from the ``mujoco:`` section of a robot YAML file.

    Keys (all optional)::

        timestep: 0.001            # s (1 kHz)
        integrator: implicitfast   # euler | implicit | implicitfast | rk4
        armature: 0.01             # rotor inertia added to every actuated joint
        joint_damping: 0.0         # passive joint damping [Nms/rad]
        default_gains: {kp: 100, kv: 5}
        gains:                     # first entry whose regex fully matches the joint wins
          - {joints: ["hip_.*", "knee_.*"], kp: 1000, kv: 30, armature: 0.1, damping: 1.0}
        wheel_joints: ["j_wheel_.*"]   # velocity actuators instead of position ones
        wheel_kv: 20.0             # velocity-actuator gain [Nms/rad]
        wheel_radius: 0.124        # if set, wheel collision = cylinder along the joint axis
        wheel_width: 0.03
        contact: {friction: [1.0, 0.005, 0.0001], solref: [0.02, 1], solimp: [0.9, 0.95, 0.001],
                  condim: 3}       # solimp: 3 or 5 terms
        cone: pyramidal            # friction cone: pyramidal | elliptic
        impratio: 1.0              # frictional-to-normal impedance ratio (> 1: less slip;
                                   # MuJoCo advises it with the elliptic cone)
        contact_pads:              # primitive collision geoms added to links (link frame)
          - {link: left_hand, shape: box, size: [0.06, 0.01, 0.05], pos: [0.06, -0.04, 0],
             rpy: [0, 0, 0], friction: 1.2}
        collision: mesh            # or {default: none, self_collision: false,
                                   #     primitive_shape: box,
                                   #     links: [{links: ["wheel_.*"], mode: mesh}]}
        foot_sensors: [left_ankle_roll_link]   # force/torque sensors at these links
        wrist_sensors: [ball1]
        imu_link: imu_link         # gyro + accelerometer + orientation
        visual_meshes: false       # load URDF <visual> meshes (unsupported formats dropped)
        gravity_compensation: false  # ideal gravity compensation routed through the actuators
                                     # (like a Franka arm's firmware; fixed-base robots only)
        gravity_feedforward: ["j_arm.*"]  # joints whose servos add the model's gravity torque
                                          # (read by the MuJoCo backend; floating base too)
    """

    timestep: float = 0.001
    integrator: str = "implicitfast"
    armature: float = 0.01
    joint_damping: float = 0.0
    default_gains: GainGroup = field(default_factory=GainGroup)
    gains: tuple[GainGroup, ...] = ()
    wheel_joints: tuple[str, ...] = ()
    wheel_kv: float = 20.0
    wheel_radius: float | None = None
    wheel_width: float = 0.03
    contact: ContactParams = field(default_factory=ContactParams)
    cone: str = "pyramidal"
    impratio: float = 1.0
    collision: CollisionOptions = field(default_factory=CollisionOptions)
    contact_pads: tuple[ContactPad, ...] = ()
    foot_sensors: tuple[str, ...] = ()
    wrist_sensors: tuple[str, ...] = ()
    imu_link: str | None = None
    visual_meshes: bool = False
    gravity_compensation: bool = False
    gravity_feedforward: tuple[str, ...] = ()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> MujocoOptions:
        """Build options from the ``mujoco:`` mapping; raise ValueError on bad keys or types."""
        if d is None:
            return cls()
        parsers = _option_parsers()
        m = _as_mapping("mujoco", d, parsers)
        return cls(**{key: parsers[key](value) for key, value in m.items()})

    def gains_for(self, joint: str) -> GainGroup:
        """Gains of the first group matching ``joint``, else :attr:`default_gains`."""
        for group in self.gains:
            if _matches(group.joints, joint):
                return group
        return self.default_gains

    def is_wheel(self, joint: str) -> bool:
        """Whether ``joint`` is a wheel (velocity-controlled, unlimited)."""
        return _matches(self.wheel_joints, joint)


def _parse_gain_list(value: object) -> tuple[GainGroup, ...]:
    if not isinstance(value, list):
        raise _fail("gains", "a list of {joints, kp, kv}", value)
    return tuple(GainGroup.from_dict(g, f"gains[{i}]") for i, g in enumerate(value))


def _parse_pad_list(value: object) -> tuple[ContactPad, ...]:
    if not isinstance(value, list):
        raise _fail("contact_pads", "a list of {link, shape, size, pos, rpy}", value)
    return tuple(ContactPad.from_dict(p, f"contact_pads[{i}]") for i, p in enumerate(value))


def _option_parsers() -> dict[str, Any]:
    return {
        "timestep": lambda v: _as_float("timestep", v, positive=True),
        "integrator": lambda v: _as_choice("integrator", v, INTEGRATORS),
        "armature": lambda v: _as_float("armature", v),
        "joint_damping": lambda v: _as_float("joint_damping", v),
        "default_gains": lambda v: GainGroup.from_dict(v, "default_gains", need_joints=False),
        "gains": _parse_gain_list,
        "wheel_joints": lambda v: _as_str_list("wheel_joints", v),
        "wheel_kv": lambda v: _as_float("wheel_kv", v),
        "wheel_radius": lambda v: _as_float("wheel_radius", v, positive=True),
        "wheel_width": lambda v: _as_float("wheel_width", v, positive=True),
        "contact": ContactParams.from_dict,
        "cone": lambda v: _as_choice("cone", v, CONES),
        "impratio": lambda v: _as_float("impratio", v, positive=True),
        "collision": CollisionOptions.from_value,
        "contact_pads": _parse_pad_list,
        "foot_sensors": lambda v: _as_str_list("foot_sensors", v),
        "wrist_sensors": lambda v: _as_str_list("wrist_sensors", v),
        "imu_link": lambda v: _as_str("imu_link", v),
        "visual_meshes": lambda v: _as_bool("visual_meshes", v),
        "gravity_compensation": lambda v: _as_bool("gravity_compensation", v),
        "gravity_feedforward": lambda v: _as_str_list("gravity_feedforward", v),
    }


# --------------------------------------------------------------------------- scene objects


def _rpy_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF convention (R = Rz(yaw) Ry(pitch) Rx(roll)) -> w-first quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@dataclass(frozen=True)
class SceneObject:
    """A box or a table added to the scene.

    ``size`` is the full extent ``[x, y, z]`` in metres (for a table: length, width and height
    of the top surface). ``pos``/``quat`` (w-first) place the box centre, or for a table the
    floor point under the centre of its top. ``fixed`` objects are welded to the world,
    the others get a free joint named like the object.
    """

    name: str
    kind: str = "box"
    size: tuple[float, float, float] = (0.1, 0.1, 0.1)
    mass: float = 1.0
    friction: float = 1.0
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    fixed: bool = False
    rgba: tuple[float, float, float, float] = (0.8, 0.45, 0.2, 1.0)

    @classmethod
    def from_dict(cls, d: object) -> SceneObject:
        """Parse ``{name, type: box|table, size, mass, friction, pose, fixed, rgba}``.

        ``pose`` is ``[x, y, z]``, ``[x, y, z, roll, pitch, yaw]`` or
        ``[x, y, z, qw, qx, qy, qz]``.
        """
        keys = ("name", "type", "size", "mass", "friction", "pose", "fixed", "rgba")
        m = _as_mapping("objects[]", d, keys)
        if "name" not in m:
            raise ValueError("scene object needs a 'name'")
        name = _as_str("objects[].name", m["name"])
        key = f"objects[{name}]"
        base = cls(name=name)
        size = _as_vector(f"{key}.size", m.get("size", base.size), (3,))
        if min(size) <= 0:
            raise _fail(f"{key}.size", "positive extents", size)
        pos, quat = _parse_pose(f"{key}.pose", m.get("pose", [0.0, 0.0, 0.0]))
        rgba = _as_vector(f"{key}.rgba", m.get("rgba", base.rgba), (4,))
        return cls(
            name=name,
            kind=_as_choice(f"{key}.type", m.get("type", "box"), ("box", "table")),
            size=(size[0], size[1], size[2]),
            mass=_as_float(f"{key}.mass", m.get("mass", base.mass), positive=True),
            friction=_as_float(f"{key}.friction", m.get("friction", base.friction)),
            pos=pos,
            quat=quat,
            fixed=_as_bool(f"{key}.fixed", m.get("fixed", base.fixed)),
            rgba=(rgba[0], rgba[1], rgba[2], rgba[3]),
        )


def _parse_pose(
    key: str, value: object
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    v = _as_vector(key, value, (3, 6, 7))
    if len(v) == 6:
        quat = _rpy_to_quat(v[3], v[4], v[5])
    elif len(v) == 7:
        norm = math.sqrt(sum(q * q for q in v[3:]))
        if norm < 1e-9:
            raise _fail(key, "a non-zero quaternion", value)
        quat = (v[3] / norm, v[4] / norm, v[5] / norm, v[6] / norm)
    else:
        quat = (1.0, 0.0, 0.0, 0.0)
    return (v[0], v[1], v[2]), quat


def scene_objects_from_list(lst: Sequence[object] | None) -> list[SceneObject]:
    """Parse a list of object mappings (see :meth:`SceneObject.from_dict`); names must be unique."""
    if lst is None:
        return []
    if not isinstance(lst, list | tuple):
        raise _fail("objects", "a list", lst)
    objects = [SceneObject.from_dict(d) for d in lst]
    names = [o.name for o in objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"duplicate scene object names: {', '.join(duplicates)}")
    return objects


# --------------------------------------------------------------------------- URDF loading


def _erd_robots_dir() -> Path | None:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        text = str(f).replace("\\", "/")
        if ERD_ROBOTS_PREFIX in text:
            prefix = text[: text.index(ERD_ROBOTS_PREFIX) + len(ERD_ROBOTS_PREFIX)]
            return Path(str(dist.locate_file(prefix)))
    return None


def resolve_package_uri(uri: str, urdf_path: Path) -> str:
    """Turn ``package://pkg/rest`` into an absolute path (other URIs: relative to the URDF).

    The package is looked up among the URDF's ancestors, in example-robot-data and in
    ``ROS_PACKAGE_PATH``; an unresolvable URI raises ValueError.
    """
    if not uri.startswith("package://"):
        path = Path(uri.removeprefix("file://"))
        return str(path if path.is_absolute() else (urdf_path.parent / path).resolve())
    package, _, rest = uri.removeprefix("package://").partition("/")
    candidates = [p for p in urdf_path.resolve().parents if p.name == package]
    erd = _erd_robots_dir()
    if erd is not None and package == "example-robot-data":
        candidates.append(erd.parent)
    for ros_path in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if ros_path:
            candidates.append(Path(ros_path) / package)
    for package_dir in candidates:
        if (package_dir / rest).exists():
            return str(package_dir / rest)
    raise ValueError(f"cannot resolve {quote(uri)} referenced by {urdf_path}")


def _prepare_urdf(urdf_path: Path, visual_meshes: bool) -> tuple[str, ET.Element]:
    """Resolve mesh paths, drop unloadable visuals and force the MuJoCo compiler flags."""
    root = ET.parse(urdf_path).getroot()
    for mesh in root.iter("mesh"):
        if "filename" in mesh.attrib:
            mesh.set("filename", resolve_package_uri(mesh.attrib["filename"], urdf_path))
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            visual_mesh = visual.find("geometry/mesh")
            filename = "" if visual_mesh is None else visual_mesh.get("filename", "")
            bad = visual_mesh is not None and not filename.lower().endswith(MESH_EXTENSIONS)
            if not visual_meshes or bad:
                link.remove(visual)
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
        raise ValueError(f"mujoco option '{key}': link '{link}' is not a body of the model")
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


# --------------------------------------------------------------------------- placement


def _geom_lowest_z(model: Any, data: Any, gid: int) -> float | None:
    """Exact lowest world z of a geom (None for planes / height fields / SDFs)."""
    kind, size = int(model.geom_type[gid]), model.geom_size[gid]
    rz = data.geom_xmat[gid].reshape(3, 3)[2]
    cz = float(data.geom_xpos[gid][2])
    geom = mujoco.mjtGeom
    if kind == geom.mjGEOM_SPHERE:
        return cz - size[0]
    if kind == geom.mjGEOM_CAPSULE:
        return cz - abs(rz[2]) * size[1] - size[0]
    if kind == geom.mjGEOM_CYLINDER:
        return cz - abs(rz[2]) * size[1] - size[0] * math.sqrt(max(0.0, 1.0 - rz[2] ** 2))
    if kind == geom.mjGEOM_BOX:
        return cz - float(np.abs(rz) @ size)
    if kind == geom.mjGEOM_ELLIPSOID:
        return cz - float(np.linalg.norm(rz * size))
    if kind == geom.mjGEOM_MESH:
        mid = int(model.geom_dataid[gid])
        start, count = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        return cz + float(np.min(model.mesh_vert[start : start + count] @ rz))
    return None


def _lowest_robot_point(model: Any, data: Any, root_body: int) -> float | None:
    """Lowest z among the robot geoms that can touch the floor."""
    lows = []
    for gid in range(model.ngeom):
        body = int(model.geom_bodyid[gid])
        if body == 0 or int(model.body_rootid[body]) != root_body:
            continue
        touches = (model.geom_contype[gid] & WORLD_CONAFFINITY) or (
            model.geom_conaffinity[gid] & WORLD_CONTYPE
        )
        low = _geom_lowest_z(model, data, gid) if touches else None
        if low is not None:
            lows.append(low)
    return min(lows) if lows else None


def _set_joint_values(model: Any, qpos: np.ndarray, values: Mapping[str, float]) -> None:
    for name, value in values.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"home posture: unknown joint '{name}'")
        if model.jnt_type[jid] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            raise ValueError(f"home posture: joint '{name}' is not a 1-dof joint")
        qpos[model.jnt_qposadr[jid]] = value


def _home_ctrl_from_qpos(model: Any, qpos: np.ndarray) -> np.ndarray:
    """Position actuators track ``qpos``; velocity actuators (wheels) get zero speed."""
    ctrl = np.zeros(model.nu)
    for aid in range(model.nu):
        is_position = model.actuator_biasprm[aid, 1] != 0
        if model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_JOINT and is_position:
            jid = int(model.actuator_trnid[aid, 0])
            ctrl[aid] = qpos[model.jnt_qposadr[jid]]
    return ctrl


def _free_joint_id(model: Any) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, FREE_JOINT_NAME))


def _ground_height(model: Any, qpos: np.ndarray, free_joint: int) -> float:
    """Root height that puts the lowest robot collision point on the floor (z = 0)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    root = int(model.body_rootid[model.jnt_bodyid[free_joint]])
    lowest = _lowest_robot_point(model, data, root)
    return float(qpos[model.jnt_qposadr[free_joint] + 2]) - (0.0 if lowest is None else lowest)


def _place_home(
    model: Any, home: Mapping[str, float], floating_base: bool, base_height: float | None
) -> None:
    """Fill the ``home`` keyframe and put the floating base on the floor (qpos0 too)."""
    qpos = model.qpos0.copy()
    _set_joint_values(model, qpos, home)
    if floating_base:
        free_joint = _free_joint_id(model)
        adr = int(model.jnt_qposadr[free_joint])
        qpos[adr : adr + 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        if base_height is None:
            base_height = _ground_height(model, qpos, free_joint)
        qpos[adr + 2] = base_height
        model.qpos0[adr : adr + 7] = qpos[adr : adr + 7]
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    model.key_qpos[key] = qpos
    model.key_ctrl[key] = _home_ctrl_from_qpos(model, qpos)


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
    spec.add_key(name=HOME_KEY, qpos=[0.0] * _spec_nq(spec), ctrl=[0.0] * len(spec.actuators))
    model = spec.compile()
    _place_home(model, home, floating_base, base_height)
    return model


def _check_patterns(spec: Any, options: MujocoOptions) -> None:
    """Every wheel / gain pattern must match at least one actuated joint."""
    names = [j.name for j in spec.joints if _is_actuated(j)]
    groups = [("wheel_joints", p) for p in options.wheel_joints] + [
        (f"gains[{i}].joints", p) for i, g in enumerate(options.gains) for p in g.joints
    ]
    for key, pattern in groups:
        if not any(re.fullmatch(pattern, n) for n in names):
            raise ValueError(f"mujoco option '{key}': '{pattern}' matches no actuated joint")


def joint_address_map(model: Any) -> dict[str, tuple[int, int]]:
    """Map every joint name to ``(qpos address, dof address)`` in ``model``."""
    return {
        model.joint(j).name: (int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]))
        for j in range(model.njnt)
    }


def home_state(
    model: Any,
    home: Mapping[str, float] | None = None,
    base_pos: Sequence[float] | None = None,
    base_quat: Sequence[float] | None = None,
) -> np.ndarray:
    """qpos of the ``home`` keyframe, optionally overriding joints and the base pose.

    ``base_quat`` is w-first (MuJoCo order).
    """
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    qpos = (model.key_qpos[key] if key >= 0 else model.qpos0).copy()
    if home:
        _set_joint_values(model, qpos, home)
    jid = _free_joint_id(model)
    if jid >= 0:
        adr = int(model.jnt_qposadr[jid])
        if base_pos is not None:
            qpos[adr : adr + 3] = base_pos
        if base_quat is not None:
            qpos[adr + 3 : adr + 7] = np.asarray(base_quat) / np.linalg.norm(base_quat)
    return qpos


def home_ctrl(model: Any, qpos: np.ndarray | None = None) -> np.ndarray:
    """ctrl holding ``qpos`` (default: the home keyframe): joint targets, zero wheel speed."""
    return _home_ctrl_from_qpos(model, home_state(model) if qpos is None else qpos)
