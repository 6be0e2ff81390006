"""Robot files (``robots/<name>.yaml``): where the URDF/SRDF come from and how to use them.

Keys (all but ``urdf`` optional)::

    name: centauro
    urdf: package://example-robot-data/robots/centauro_description/urdf/centauro.urdf
    srdf: package://example-robot-data/robots/centauro_description/srdf/centauro.srdf
    floating_base: true          # add a free-flyer root joint
    home: homing_nominal         # SRDF group_state used as the default posture
    home_overrides: {j_arm1_4: -2.0}
    exclude_joints: [neck_velodyne]   # passive/sensor joints, locked at home
    continuous_joints: [j_wheel_1]    # revolute joints without position limits
    position_limits: {knee_pitch_1: [-2.0, 0.5]}   # override URDF limits
    velocity_limits: {j_wheel_1: 10.0}             # or one number for every joint
    ground_frames: [contact_1, contact_2]          # floating base placed with these on z = 0
    frames:                      # extra frames fixed to a link (e.g. soles, tool tips)
      left_sole: {parent: left_ankle_roll_link, xyz: [0, 0, -0.035], rpy: [0, 0, 0]}
    mujoco: {...}                # simulation options (read by the MuJoCo backend)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.textfiles import read_text
from cartesio_cli.validation import quote
from cartesio_cli.yamlfile import load_yaml

_KNOWN_KEYS = {
    "name",
    "urdf",
    "srdf",
    "floating_base",
    "home",
    "home_overrides",
    "exclude_joints",
    "continuous_joints",
    "position_limits",
    "velocity_limits",
    "ground_frames",
    "frames",
    "mujoco",
    "scene",
}


@dataclass(frozen=True)
class ExtraFrame:
    """A frame the robot file adds, fixed to ``parent`` (a link or frame of the URDF)."""

    parent: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _parse_frames(value: dict[str, Any], source: Path | None) -> dict[str, ExtraFrame]:
    frames = {}
    for name, spec in value.items():
        key = f"frames.{name}"
        if not isinstance(spec, dict) or "parent" not in spec:
            raise CartesioError(
                "expected {parent: link, xyz: [x, y, z], rpy: [r, p, y]}", key=key, file=source
            )
        unknown = set(spec) - {"parent", "xyz", "rpy"}
        if unknown:
            raise CartesioError(f"unknown keys {sorted(unknown)}", key=key, file=source)
        vectors = []
        for part in ("xyz", "rpy"):
            v = spec.get(part, [0.0, 0.0, 0.0])
            if not (
                isinstance(v, list)
                and len(v) == 3
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
            ):
                raise CartesioError(
                    f"{part}: expected 3 numbers, got {quote(v)}", key=key, file=source
                )
            vectors.append((float(v[0]), float(v[1]), float(v[2])))
        frames[str(name)] = ExtraFrame(str(spec["parent"]), vectors[0], vectors[1])
    return frames


@dataclass
class RobotConfig:
    """A validated robot file (or the equivalent built from ``--urdf/--srdf`` flags)."""

    urdf: Path
    srdf: Path | None = None
    name: str = "robot"
    floating_base: bool = False
    home: str | None = None
    home_overrides: dict[str, float] = field(default_factory=dict)
    exclude_joints: list[str] = field(default_factory=list)
    continuous_joints: list[str] = field(default_factory=list)
    position_limits: dict[str, tuple[float, float]] = field(default_factory=dict)
    velocity_limits: dict[str, float] | float | None = None
    ground_frames: list[str] = field(default_factory=list)
    frames: dict[str, ExtraFrame] = field(default_factory=dict)
    mujoco: dict[str, Any] = field(default_factory=dict)
    scene: list[dict[str, Any]] = field(default_factory=list)
    source: Path | None = None
    # The URDF/SRDF as written (package:// URI or path): the same on every machine.
    urdf_uri: str = ""
    srdf_uri: str = ""

    @classmethod
    def load(cls, path: str | Path) -> RobotConfig:
        """Read and validate a robot YAML file."""
        path = Path(path)
        data = load_yaml(read_text(path, "robot file", 256_000), path)
        if not isinstance(data, dict):
            raise CartesioError("a robot file must be a mapping of keys", file=path)
        return cls.from_dict(data, base_dir=path.parent, source=path)

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], base_dir: Path | None = None, source: Path | None = None
    ) -> RobotConfig:
        """Validate a robot description given as a mapping."""
        where = {"file": source}
        for key in data:
            if key not in _KNOWN_KEYS:
                raise CartesioError(
                    "unknown key",
                    key=str(key),
                    suggestions=close_matches(str(key), _KNOWN_KEYS),
                    **where,  # type: ignore[arg-type]
                )
        if "urdf" not in data:
            raise CartesioError("missing required key", key="urdf", file=source)

        def resolve(key: str) -> Path:
            try:
                return resolve_uri(str(data[key]), base_dir)
            except CartesioError as exc:
                raise CartesioError(exc.message, key=key, file=source) from None

        def typed(key: str, kind: type | tuple[type, ...], default: Any) -> Any:
            value = data.get(key, default)
            if value is not None and not isinstance(value, kind):
                raise CartesioError(
                    f"expected {_kind_name(kind)}, got {quote(value)}", key=key, file=source
                )
            return value

        limits: dict[str, tuple[float, float]] = {}
        for joint, pair in (typed("position_limits", dict, {}) or {}).items():
            if not (isinstance(pair, list | tuple) and len(pair) == 2 and pair[0] <= pair[1]):
                raise CartesioError(
                    f"joint '{joint}': expected [min, max] with min <= max, got {quote(pair)}",
                    key="position_limits",
                    file=source,
                )
            limits[str(joint)] = (float(pair[0]), float(pair[1]))
        vel = typed("velocity_limits", (dict, int, float), None)
        return cls(
            urdf=resolve("urdf"),
            srdf=resolve("srdf") if data.get("srdf") else None,
            name=str(data.get("name", source.stem if source else "robot")),
            floating_base=bool(typed("floating_base", bool, False)),
            home=typed("home", str, None),
            home_overrides={str(k): float(v) for k, v in typed("home_overrides", dict, {}).items()},
            exclude_joints=[str(j) for j in typed("exclude_joints", list, [])],
            continuous_joints=[str(j) for j in typed("continuous_joints", list, [])],
            position_limits=limits,
            velocity_limits=vel,
            ground_frames=[str(f) for f in typed("ground_frames", list, [])],
            frames=_parse_frames(typed("frames", dict, {}), source),
            mujoco=typed("mujoco", dict, {}),
            scene=typed("scene", list, []),
            source=source,
            urdf_uri=str(data["urdf"]),
            srdf_uri=str(data.get("srdf") or ""),
        )


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {dict: "a mapping", list: "a list", str: "a string", bool: "true/false"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)
