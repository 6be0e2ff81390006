"""The robot's URDF as a viewer needs it (``/robot_description``): RViz, Foxglove.

Two changes to the URDF as loaded: every link is renamed like its TF frame (``ci/<link>``,
see :mod:`cartesio_cli.robot.tf_tree`), so the model sits on the published TF without any
viewer setting; and, for a live viewer, every mesh ``filename`` becomes an absolute
``file://`` URI resolved on this machine (``package://`` URIs need a ROS package index that a
pip install has not). A recording keeps the meshes as the URDF writes them
(``local_meshes=False``): a bag must not depend on where this checkout is installed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.robot.tf_tree import TF_PREFIX, tf_frame


def viewer_urdf(urdf: Path, prefix: str = TF_PREFIX, local_meshes: bool = True) -> str:
    """The text of ``urdf`` with links named ``<prefix><link>`` (and, with ``local_meshes``,
    meshes as ``file://`` URIs on this machine)."""
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise CartesioError(f"cannot read the URDF: {exc}", file=urdf) from None
    for link in root.iter("link"):
        link.set("name", tf_frame(link.get("name", ""), prefix))
    for joint in root.iter("joint"):
        for tag in ("parent", "child"):
            element = joint.find(tag)
            if element is not None and element.get("link"):
                element.set("link", tf_frame(element.get("link", ""), prefix))
    for mesh in root.iter("mesh") if local_meshes else ():
        filename = mesh.get("filename", "")
        try:
            mesh.set("filename", resolve_uri(filename, urdf.parent).as_uri())
        except CartesioError:
            continue  # a missing mesh stays as written: the viewer says which
    return ET.tostring(root, encoding="unicode")
