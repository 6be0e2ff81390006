"""The parts of an SRDF that cartesio uses: groups (joints, links, chains) and group states."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from cartesio_cli.errors import CartesioError


@dataclass
class SrdfGroup:
    """A named group: its chains (base, tip), joints, links and subgroups."""

    name: str
    chains: list[tuple[str, str]] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    links: list[str] = field(default_factory=list)
    subgroups: list[str] = field(default_factory=list)


@dataclass
class Srdf:
    """Semantic description of a robot."""

    robot_name: str
    groups: dict[str, SrdfGroup]
    group_states: dict[str, dict[str, float]]
    passive_joints: list[str]

    @classmethod
    def load(cls, path: Path) -> Srdf:
        """Parse an SRDF file; raise :class:`CartesioError` naming the file on bad XML."""
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise CartesioError(f"invalid SRDF XML: {exc}", file=path) from None
        groups: dict[str, SrdfGroup] = {}
        for g in root.iter("group"):
            group = SrdfGroup(name=g.get("name", ""))
            for child in g:
                name = child.get("name")
                if child.tag == "chain":
                    group.chains.append((child.get("base_link", ""), child.get("tip_link", "")))
                elif child.tag == "joint" and name:
                    group.joints.append(name)
                elif child.tag == "link" and name:
                    group.links.append(name)
                elif child.tag == "group" and name:
                    group.subgroups.append(name)
            groups[group.name] = group
        states: dict[str, dict[str, float]] = {}
        for s in root.iter("group_state"):
            values = states.setdefault(s.get("name", ""), {})
            for j in s.iter("joint"):
                try:
                    values[j.get("name", "")] = float(j.get("value", "0").split()[0])
                except ValueError:
                    raise CartesioError(
                        f"group_state '{s.get('name')}': joint '{j.get('name')}' has "
                        f"a non-numeric value '{j.get('value')}'",
                        file=path,
                    ) from None
        passive = [p.get("name", "") for p in root.iter("passive_joint")]
        return cls(root.get("name", ""), groups, states, passive)
