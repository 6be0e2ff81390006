"""One capsule per link, fitted to the link's URDF geometry.

A link's geometry — its ``<collision>`` elements, or its ``<visual>`` ones when it has no
collision element — becomes a cloud of balls (points with a radius) in the link frame: the
convex-hull vertices of a mesh (scaled), a box's corners, points around a cylinder's end
circles, a sphere's or a capsule's centres with their radius. :func:`fit_capsule` returns the
capsule enclosing every ball: for a candidate axis ``u`` the points are projected on the plane
normal to ``u``, the axis line is placed at the centre of their smallest enclosing circle
(radius ``r``), and the segment's ends are the tightest ones whose hemispherical caps still
hold every point; the axis is the best of the three principal axes of the cloud, refined by a
Nelder–Mead search over its direction minimising the capsule's volume. The returned radius is
recomputed as the largest distance of a ball's surface to the final segment, so the capsule
encloses the geometry exactly (up to the mesh's own resolution).
"""

from __future__ import annotations

import contextlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.contact_pads import ContactPad
from cartesio_cli.robot.resources import resolve_uri

#: Points per end circle of a cylinder (the chord's sag, r (1 − cos(π/n)), is added to r).
CYLINDER_POINTS = 48
#: Points sampled on the rim of a projected ball (the sag is covered by the exact radius).
DISC_POINTS = 16
#: Largest number of points a mesh contributes (its convex hull's vertices, subsampled).
MAX_MESH_POINTS = 4000


@dataclass(frozen=True)
class Capsule:
    """The set of points within ``radius`` of the segment ``[a, b]`` (link frame, metres)."""

    a: tuple[float, ...]
    b: tuple[float, ...]
    radius: float

    @property
    def length(self) -> float:
        """Length of the segment (0 for a sphere)."""
        return float(np.linalg.norm(np.subtract(self.b, self.a)))

    @property
    def volume(self) -> float:
        """Volume of the capsule (m³)."""
        r = self.radius
        return math.pi * r * r * self.length + 4.0 / 3.0 * math.pi * r**3


@dataclass(frozen=True)
class Balls:
    """Points (n × 3, link frame) each with a radius (n): the geometry to enclose."""

    points: np.ndarray
    radii: np.ndarray


def _floats(text: str | None, n: int, default: float, what: str, path: Path) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        raise CartesioError(f"{what}: expected numbers, got '{text}'", file=path) from None
    if len(values) == 1 and n == 3:
        values *= 3
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise CartesioError(f"{what}: expected {n} finite numbers, got '{text}'", file=path)
    return np.array(values)


def _mesh_points(filename: Path, scale: np.ndarray, what: str, urdf: Path) -> np.ndarray:
    import trimesh

    try:
        mesh: Any = trimesh.load(str(filename), force="mesh", process=False)
        vertices = np.asarray(mesh.vertices, dtype=float)
        if len(vertices) >= 4:
            with contextlib.suppress(Exception):  # a flat mesh has no 3-D hull: keep them all
                vertices = np.asarray(mesh.convex_hull.vertices, dtype=float)
    except Exception as exc:
        raise CartesioError(f"{what}: cannot read mesh {filename}: {exc}", file=urdf) from None
    if len(vertices) == 0:
        raise CartesioError(f"{what}: mesh {filename} has no vertices", file=urdf)
    if len(vertices) > MAX_MESH_POINTS:
        vertices = vertices[np.linspace(0, len(vertices) - 1, MAX_MESH_POINTS).astype(int)]
    return vertices * scale


def _element_balls(element: ET.Element, urdf: Path, what: str) -> Balls | None:
    """The balls of one ``<collision>``/``<visual>`` element, in the link frame."""
    geometry = element.find("geometry")
    if geometry is None or len(geometry) == 0:
        return None
    shape = geometry[0]
    origin = element.find("origin")
    xyz = _floats(None if origin is None else origin.get("xyz"), 3, 0.0, what, urdf)
    rpy = _floats(None if origin is None else origin.get("rpy"), 3, 0.0, what, urdf)
    rotation = pin.rpy.rpyToMatrix(rpy)
    if shape.tag == "mesh":
        filename = resolve_uri(shape.get("filename", ""), urdf.parent)
        scale = _floats(shape.get("scale"), 3, 1.0, f"{what} mesh scale", urdf)
        points = _mesh_points(filename, scale, what, urdf)
        return Balls(points @ rotation.T + xyz, np.zeros(len(points)))
    if shape.tag == "box":
        size = _floats(shape.get("size"), 3, 0.0, f"{what} box size", urdf)
    elif shape.tag in ("cylinder", "capsule"):
        radius = _floats(shape.get("radius"), 1, 0.0, f"{what} radius", urdf)[0]
        length = _floats(shape.get("length"), 1, 0.0, f"{what} length", urdf)[0]
        size = np.array([radius, length])
    elif shape.tag == "sphere":
        size = _floats(shape.get("radius"), 1, 0.0, f"{what} radius", urdf)
    else:
        return None
    return primitive_balls(shape.tag, size, rotation, xyz)


def primitive_balls(
    kind: str, size: Sequence[float] | np.ndarray, rotation: np.ndarray, origin: Any
) -> Balls:
    """The balls of a primitive placed at ``origin`` with ``rotation`` (URDF sizes: a box's
    full extents; a cylinder's or capsule's radius and length, along its z; a sphere's
    radius)."""
    radii: np.ndarray | float = 0.0
    if kind == "box":
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        points = corners * (0.5 * np.asarray(size, dtype=float))
    elif kind in ("cylinder", "capsule"):
        radius, length = float(size[0]), float(size[1])
        if kind == "capsule":
            points, radii = np.array([[0, 0, -length / 2], [0, 0, length / 2]]), radius
        else:
            angle = np.linspace(0, 2 * math.pi, CYLINDER_POINTS, endpoint=False)
            ring = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
            points = np.vstack(
                [np.column_stack([ring, np.full(len(ring), z)]) for z in (-length / 2, length / 2)]
            )
            radii = radius * (1.0 - math.cos(math.pi / CYLINDER_POINTS))
    elif kind == "sphere":
        points, radii = np.zeros((1, 3)), float(size[0])
    else:
        raise ValueError(f"not a primitive: {kind}")
    points = np.asarray(points, dtype=float) @ rotation.T + np.asarray(origin, dtype=float)
    return Balls(points, np.broadcast_to(np.asarray(radii, dtype=float), len(points)).copy())


def pad_balls(pad: ContactPad) -> Balls:
    """A contact pad's balls in its link's frame (MuJoCo sizes: half extents, half length)."""
    size = np.asarray(pad.size, dtype=float)
    urdf_size = 2.0 * size if pad.shape == "box" else size.copy()
    if pad.shape in ("capsule", "cylinder"):
        urdf_size[1] *= 2.0
    w, x, y, z = pad.quat
    rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
    return primitive_balls(pad.shape, urdf_size, rotation, pad.pos)


def link_geometry(urdf: Path, pads: Sequence[ContactPad] = ()) -> dict[str, tuple[Balls, str]]:
    """Every link's geometry as balls in its frame, and where it came from (``collision`` or,
    for a link without a collision element, ``visual``; ``+ pads`` with contact pads, which
    are added to their links); links with none of them are left out."""
    found = _urdf_geometry(urdf)
    for pad in pads:
        extra = pad_balls(pad)
        if pad.link in found:
            balls, source = found[pad.link]
            merged = Balls(
                np.vstack([balls.points, extra.points]), np.concatenate([balls.radii, extra.radii])
            )
            found[pad.link] = (merged, source if source.endswith("+ pads") else f"{source} + pads")
        else:
            found[pad.link] = (extra, "pads")
    return found


def _urdf_geometry(urdf: Path) -> dict[str, tuple[Balls, str]]:
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise CartesioError(f"cannot read URDF: {exc}", file=urdf) from None
    found: dict[str, tuple[Balls, str]] = {}
    for link in root.iter("link"):
        name = link.get("name", "")
        for source in ("collision", "visual"):
            parts = [
                _element_balls(element, urdf, f"link '{name}' {source}")
                for element in link.findall(source)
            ]
            balls = [b for b in parts if b is not None]
            if balls:
                found[name] = (
                    Balls(
                        np.vstack([b.points for b in balls]),
                        np.concatenate([b.radii for b in balls]),
                    ),
                    source,
                )
                break
    return found


# --------------------------------------------------------------------------- fitting


Circle = tuple[float, float, float]  # centre x, y and radius


def _circle_two(p: tuple[float, float], q: tuple[float, float]) -> Circle:
    x, y = 0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])
    return x, y, math.hypot(p[0] - x, p[1] - y)


def _circle_three(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> Circle:
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-18:  # collinear: the circle on the two farthest apart
        return max((_circle_two(a, b), _circle_two(a, c), _circle_two(b, c)), key=lambda k: k[2])
    aa, bb, cc = a[0] ** 2 + a[1] ** 2, b[0] ** 2 + b[1] ** 2, c[0] ** 2 + c[1] ** 2
    x = (aa * (b[1] - c[1]) + bb * (c[1] - a[1]) + cc * (a[1] - b[1])) / d
    y = (aa * (c[0] - b[0]) + bb * (a[0] - c[0]) + cc * (b[0] - a[0])) / d
    return x, y, math.hypot(a[0] - x, a[1] - y)


def _enclosing_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle holding 2-D ``points`` (Welzl's algorithm, iterative form; expected
    linear time for points in random order)."""
    pts = [(float(x), float(y)) for x, y in points]

    def outside(p: tuple[float, float], circle: Circle) -> bool:
        return math.hypot(p[0] - circle[0], p[1] - circle[1]) > circle[2] * (1 + 1e-12) + 1e-15

    circle: Circle = (pts[0][0], pts[0][1], 0.0)
    for i in range(1, len(pts)):
        p = pts[i]
        if not outside(p, circle):
            continue
        circle = (p[0], p[1], 0.0)
        for j in range(i):
            q = pts[j]
            if not outside(q, circle):
                continue
            circle = _circle_two(p, q)
            for k in range(j):
                if outside(pts[k], circle):
                    circle = _circle_three(p, q, pts[k])
    return np.array(circle[:2]), circle[2]


def _planar_outline(planar: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Points whose enclosing circle holds the discs ``(planar, radii)``: each disc's rim
    sampled (16 points), then only the 2-D convex hull's vertices."""
    discs = radii > 0
    rims = [planar[~discs]]
    if np.any(discs):
        angle = np.linspace(0.0, 2.0 * math.pi, DISC_POINTS, endpoint=False)
        ring = np.column_stack([np.cos(angle), np.sin(angle)])
        rims += [c + r * ring for c, r in zip(planar[discs], radii[discs], strict=True)]
    outline = np.vstack(rims)
    if len(outline) > 3:
        from scipy.spatial import ConvexHull, QhullError

        with contextlib.suppress(QhullError):  # collinear points: keep them all
            outline = outline[ConvexHull(outline).vertices]
    return outline


def _capsule_along(axis: np.ndarray, balls: Balls) -> Capsule:
    """The tight capsule with its segment along ``axis`` (unit) enclosing ``balls``."""
    p, rho = balls.points, balls.radii
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    planar = np.column_stack([p @ e1, p @ e2])
    outline = _planar_outline(planar, rho)
    order = np.random.default_rng(0).permutation(len(outline))  # Welzl: expected O(n)
    centre, _ = _enclosing_circle(outline[order])
    radius = float(np.max(np.linalg.norm(planar - centre, axis=1) + rho))
    t = p @ axis
    spread = np.linalg.norm(planar - centre, axis=1)
    room = np.sqrt(np.maximum((radius - rho) ** 2 - spread**2, 0.0))
    top, bottom = float(np.max(t - room)), float(np.min(t + room))
    if bottom > top:  # every point fits in a sphere around the axis: a single centre
        top = bottom = 0.5 * (top + bottom)
    base = centre[0] * e1 + centre[1] * e2
    a, b = base + bottom * axis, base + top * axis
    return Capsule(tuple(a), tuple(b), _enclosing_radius(a, b, balls))


def _enclosing_radius(a: np.ndarray, b: np.ndarray, balls: Balls) -> float:
    """Largest distance of a ball's surface to the segment ``[a, b]``."""
    d = b - a
    length2 = float(d @ d)
    s = np.zeros(len(balls.points))
    if length2 > 0:
        s = np.clip((balls.points - a) @ d / length2, 0.0, 1.0)
    closest = a + s[:, None] * d
    return float(np.max(np.linalg.norm(balls.points - closest, axis=1) + balls.radii))


def _direction(angles: np.ndarray) -> np.ndarray:
    theta, phi = angles
    return np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )


def _hull_of(balls: Balls) -> Balls:
    """The balls with every zero-radius point inside the others' 3-D convex hull dropped."""
    bare = balls.radii == 0
    if np.count_nonzero(bare) <= 4:
        return balls
    from scipy.spatial import ConvexHull, QhullError

    try:
        kept = ConvexHull(balls.points[bare]).vertices
    except QhullError:  # flat: keep them all
        return balls
    points = np.vstack([balls.points[bare][kept], balls.points[~bare]])
    return Balls(points, np.concatenate([np.zeros(len(kept)), balls.radii[~bare]]))


def fit_capsule(balls: Balls) -> Capsule:
    """The capsule enclosing ``balls``, of (locally) least volume; see the module docstring."""
    balls = _hull_of(balls)
    points = balls.points
    if len(points) == 1:
        return Capsule(tuple(points[0]), tuple(points[0]), float(balls.radii[0]))
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    candidates = [_capsule_along(vectors[:, k], balls) for k in range(3)]
    best = min(candidates, key=lambda c: c.volume)
    axis = np.subtract(best.b, best.a)
    if np.linalg.norm(axis) < 1e-12:
        return best
    axis /= np.linalg.norm(axis)
    from scipy.optimize import minimize

    start = np.array([math.acos(np.clip(axis[2], -1.0, 1.0)), math.atan2(axis[1], axis[0])])
    found = minimize(
        lambda x: _capsule_along(_direction(x), balls).volume,
        start,
        method="Nelder-Mead",
        options={"xatol": 1e-4, "fatol": 1e-12, "maxiter": 120},
    )
    refined = _capsule_along(_direction(found.x), balls)
    return refined if refined.volume < best.volume else best
