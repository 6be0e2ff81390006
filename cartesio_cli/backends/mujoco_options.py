"""Options of the MuJoCo scene: the ``mujoco:`` section of a robot file, parsed and checked.

Plain data, no MuJoCo import (:mod:`cartesio_cli.backends.mujoco_scene` applies them). A bad
key or value raises :class:`~cartesio_cli.errors.CartesioError` naming the key as a path,
e.g. ``mujoco.gains[0].kp must be a finite number in [0, inf], got 'x'``; the caller adds
the robot file.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.contact_pads import ContactPad
from cartesio_cli.stack.scene import checked_keys, numbers
from cartesio_cli.validation import boolean, choice, integer, number, positive, quote, sequence
from cartesio_cli.validation import name as checked_name

__all__ = [
    "CONES",
    "INTEGRATORS",
    "PRIMITIVE_SHAPES",
    "CollisionOptions",
    "CollisionRule",
    "ContactPad",
    "ContactParams",
    "GainGroup",
    "MujocoOptions",
]

COLLISION_MODES = ("mesh", "primitive", "none")
PRIMITIVE_SHAPES = ("box", "capsule", "cylinder", "sphere", "ellipsoid")
CONES = ("pyramidal", "elliptic")
INTEGRATORS = ("euler", "implicit", "implicitfast", "rk4")
CONDIMS = (1, 3, 4, 6)


# --------------------------------------------------------------------------- value rules


def _key(key: str) -> str:
    return f"mujoco.{key}"


def _as_float(key: str, value: object, strictly_positive: bool = False) -> float:
    if strictly_positive:
        return positive(value, _key(key))
    return number(value, _key(key), 0.0)


def _as_str_list(key: str, value: object) -> tuple[str, ...]:
    """A name / regular expression, or a list of them."""
    items = sequence([value] if isinstance(value, str) else value, _key(key))
    patterns = tuple(checked_name(p, f"{_key(key)}[{i}]") for i, p in enumerate(items))
    for i, pattern in enumerate(patterns):
        try:
            re.compile(pattern)
        except re.error as exc:
            raise CartesioError(
                f"{_key(key)}[{i}] must be a regular expression, got {quote(pattern)} ({exc})"
            ) from None
    return patterns


def _as_vector(key: str, value: object, sizes: Sequence[int]) -> tuple[float, ...]:
    return numbers(value, _key(key), sizes)


def _as_mapping(key: str, value: object, allowed: Sequence[str]) -> dict[str, Any]:
    return checked_keys(value, _key(key), allowed)


def _required(key: str, m: Mapping[str, Any], needed: Sequence[str]) -> None:
    missing = [k for k in needed if k not in m]
    if missing:
        raise CartesioError(f"{_key(key)} needs {' and '.join(repr(k) for k in needed)}")


def _matches(patterns: Sequence[str], name: str) -> bool:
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
        if need_joints:
            _required(key, m, ("joints",))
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
        condim = integer(m.get("condim", base.condim), _key("contact.condim"), 1, 6)
        if condim not in CONDIMS:
            raise CartesioError(f"{_key('contact.condim')} must be 1, 3, 4 or 6, got {condim}")
        return cls(friction=friction, solref=solref, solimp=solimp, condim=condim)


@dataclass(frozen=True)
class CollisionRule:
    """Collision mode (``mesh``, ``primitive`` or ``none``) for links matching ``links``."""

    links: tuple[str, ...]
    mode: str

    @classmethod
    def from_dict(cls, d: object, key: str) -> CollisionRule:
        """Parse ``{links: [...], mode: mesh|primitive|none}``."""
        m = _as_mapping(key, d, ("links", "mode"))
        _required(key, m, ("links", "mode"))
        return cls(
            links=_as_str_list(f"{key}.links", m["links"]),
            mode=choice(m["mode"], _key(f"{key}.mode"), COLLISION_MODES),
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
            return cls(default=choice(value, _key("collision"), COLLISION_MODES))
        keys = ("default", "links", "self_collision", "primitive_shape")
        m = _as_mapping("collision", value, keys)
        rules = sequence(m.get("links", []), _key("collision.links"))
        base = cls()
        return cls(
            default=choice(
                m.get("default", base.default), _key("collision.default"), COLLISION_MODES
            ),
            links=tuple(
                CollisionRule.from_dict(r, f"collision.links[{i}]") for i, r in enumerate(rules)
            ),
            self_collision=boolean(
                m.get("self_collision", base.self_collision), _key("collision.self_collision")
            ),
            primitive_shape=choice(
                m.get("primitive_shape", base.primitive_shape),
                _key("collision.primitive_shape"),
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
        """Build options from the ``mujoco:`` mapping; raise CartesioError on bad keys or types."""
        if d is None:
            return cls()
        parsers = _option_parsers()
        m = checked_keys(d, "mujoco", tuple(parsers))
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
    groups = sequence(value, _key("gains"))
    return tuple(GainGroup.from_dict(g, f"gains[{i}]") for i, g in enumerate(groups))


def _parse_pad_list(value: object) -> tuple[ContactPad, ...]:
    pads = sequence(value, _key("contact_pads"))
    return tuple(ContactPad.from_dict(p, _key(f"contact_pads[{i}]")) for i, p in enumerate(pads))


def _option_parsers() -> dict[str, Any]:
    return {
        "timestep": lambda v: _as_float("timestep", v, strictly_positive=True),
        "integrator": lambda v: choice(v, _key("integrator"), INTEGRATORS),
        "armature": lambda v: _as_float("armature", v),
        "joint_damping": lambda v: _as_float("joint_damping", v),
        "default_gains": lambda v: GainGroup.from_dict(v, "default_gains", need_joints=False),
        "gains": _parse_gain_list,
        "wheel_joints": lambda v: _as_str_list("wheel_joints", v),
        "wheel_kv": lambda v: _as_float("wheel_kv", v),
        "wheel_radius": lambda v: _as_float("wheel_radius", v, strictly_positive=True),
        "wheel_width": lambda v: _as_float("wheel_width", v, strictly_positive=True),
        "contact": ContactParams.from_dict,
        "cone": lambda v: choice(v, _key("cone"), CONES),
        "impratio": lambda v: _as_float("impratio", v, strictly_positive=True),
        "collision": CollisionOptions.from_value,
        "contact_pads": _parse_pad_list,
        "foot_sensors": lambda v: _as_str_list("foot_sensors", v),
        "wrist_sensors": lambda v: _as_str_list("wrist_sensors", v),
        "imu_link": lambda v: checked_name(v, _key("imu_link")),
        "visual_meshes": lambda v: boolean(v, _key("visual_meshes")),
        "gravity_compensation": lambda v: boolean(v, _key("gravity_compensation")),
        "gravity_feedforward": lambda v: _as_str_list("gravity_feedforward", v),
    }
