"""Contact pads: primitive collision shapes a robot file adds to links (``mujoco.contact_pads``).

A pad is part of the robot's body — a palm pad on a hand whose URDF has no collision
geometry — so both the simulator (:mod:`cartesio_cli.backends.mujoco_scene`) and the
collision capsules (:mod:`cartesio_cli.robot.collision`) use it: what MuJoCo can collide,
collision avoidance must enclose.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cartesio_cli.errors import CartesioError
from cartesio_cli.validation import checked_keys, choice, number, numbers, rpy_to_quat, sequence
from cartesio_cli.validation import name as checked_name

PAD_SIZES = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2}  # MuJoCo size terms per shape
PAD_KEYS = ("link", "shape", "size", "pos", "rpy", "friction")


@dataclass(frozen=True)
class ContactPad:
    """A primitive collision geom added to a link, e.g. a palm pad on a hand without one.

    ``size`` follows MuJoCo (half extents for a box, radius [and half length] for spheres,
    capsules and cylinders, along the pad's local z); ``pos``/``rpy`` place it in the link
    frame. ``friction`` (the sliding coefficient) overrides ``contact.friction[0]``.
    """

    link: str
    shape: str = "box"
    size: tuple[float, ...] = (0.01, 0.01, 0.01)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    friction: float | None = None

    @classmethod
    def from_dict(cls, d: object, what: str) -> ContactPad:
        """Parse ``{link, shape: box|sphere|capsule|cylinder, size, pos, rpy, friction}``;
        ``what`` names the entry in messages (``mujoco.contact_pads[0]``)."""
        m = checked_keys(d, what, PAD_KEYS)
        needed = ("link", "size")
        if any(k not in m for k in needed):
            raise CartesioError(f"{what} needs {' and '.join(repr(k) for k in needed)}")
        shape = choice(m.get("shape", "box"), f"{what}.shape", tuple(PAD_SIZES))
        size = numbers(m["size"], f"{what}.size", (PAD_SIZES[shape],), 0.0, low_open=True)
        pos = numbers(m.get("pos", [0.0, 0.0, 0.0]), f"{what}.pos", (3,))
        rpy = numbers(m.get("rpy", [0.0, 0.0, 0.0]), f"{what}.rpy", (3,))
        friction = m.get("friction")
        return cls(
            link=checked_name(m["link"], f"{what}.link"),
            shape=shape,
            size=size,
            pos=(pos[0], pos[1], pos[2]),
            quat=rpy_to_quat(rpy[0], rpy[1], rpy[2]),
            friction=None if friction is None else number(friction, f"{what}.friction", 0.0),
        )


def contact_pads(mujoco: Mapping[str, Any] | None) -> tuple[ContactPad, ...]:
    """The pads of a robot file's ``mujoco:`` section (none without one)."""
    if not mujoco or mujoco.get("contact_pads") is None:
        return ()
    pads = sequence(mujoco["contact_pads"], "mujoco.contact_pads")
    return tuple(ContactPad.from_dict(p, f"mujoco.contact_pads[{i}]") for i, p in enumerate(pads))
