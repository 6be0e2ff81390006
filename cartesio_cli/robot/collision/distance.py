"""Pure distance kernels, vectorised over pairs (one row per pair; nothing is kept).

Conventions: a capsule is a segment ``[p0, p1]`` with a radius; every kernel returns the
signed distance ``d`` (negative when the shapes overlap), the witness points ``pa``/``pb`` on
the two surfaces and the unit normal ``n`` from ``a`` to ``b`` (``pb − pa = d n``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Shortest segment the kernels take (m): a sphere is a capsule this long (the ends are
#: nudged apart along z at setup, :func:`lengthen`), so that no division is by zero.
MIN_SEGMENT = 1e-6
#: Below this relative ``1 − cos²`` two segments are parallel: any closest pair is taken.
PARALLEL = 1e-12
#: Distance between segments below which the normal comes from their directions (m).
TOUCHING = 1e-12

Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


def lengthen(ends: np.ndarray) -> np.ndarray:
    """Segment ends (n × 2 × 3) with every segment at least :data:`MIN_SEGMENT` long (a
    shorter one is stretched about its middle along its direction, or along z)."""
    ends = np.array(ends, dtype=float)
    middle = 0.5 * (ends[:, 0] + ends[:, 1])
    axis = ends[:, 1] - ends[:, 0]
    length = np.linalg.norm(axis, axis=1)
    short = length < MIN_SEGMENT
    axis[short & (length < 1e-12)] = (0.0, 0.0, 1.0)
    length = np.linalg.norm(axis, axis=1)
    half = 0.5 * MIN_SEGMENT * axis[short] / length[short, None]
    ends[short, 0], ends[short, 1] = middle[short] - half, middle[short] + half
    return ends


def closest_parameters(
    p: np.ndarray, u: np.ndarray, q: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``s, t ∈ [0, 1]`` of the closest points ``p + s u`` and ``q + t w`` of two
    segments, at least :data:`MIN_SEGMENT` long (rows are pairs).

    After Ericson, *Real-Time Collision Detection*, §5.1.9: ``s`` minimises the distance of
    the two lines, clamped to [0, 1]; ``t`` is then the parameter of the point of the second
    line nearest ``p + s u``, and when it has to be clamped, ``s`` is re-solved for the
    clamped ``t``. Parallel segments take ``s`` at an end (any closest pair will do).
    """
    vectors = np.stack((u, w, p - q))
    gram = np.einsum("aki,bki->kab", vectors, vectors)
    a, e, b, c, f = gram[:, 0, 0], gram[:, 1, 1], gram[:, 0, 1], gram[:, 0, 2], gram[:, 1, 2]
    ae = a * e
    s = b * f
    s -= c * e
    s /= np.maximum(ae - b * b, PARALLEL * ae)
    np.clip(s, 0.0, 1.0, out=s)
    t = b * s
    t += f
    t /= e
    s = np.where(t < 0.0, -c, np.where(t > 1.0, b - c, s * a))
    s /= a
    np.clip(s, 0.0, 1.0, out=s)
    np.clip(t, 0.0, 1.0, out=t)
    return s, t


def capsule_capsule(
    p0: np.ndarray,
    p1: np.ndarray,
    ra: np.ndarray,
    q0: np.ndarray,
    q1: np.ndarray,
    rb: np.ndarray,
) -> Arrays:
    """``d, pa, pb, n`` of capsules ``([p0, p1], ra)`` and ``([q0, q1], rb)`` (rows: pairs;
    segments at least :data:`MIN_SEGMENT` long).

    Segments that cross (``d = −ra − rb``) take a normal across both directions, so the
    distance still has a direction to grow in.
    """
    u, w = p1 - p0, q1 - q0
    s, t = closest_parameters(p0, u, q0, w)
    ca = u * s[:, None]
    ca += p0
    cb = w * t[:, None]
    cb += q0
    delta = cb - ca
    gap = np.sqrt(_dot(delta, delta))
    crossing = gap < TOUCHING
    if np.count_nonzero(crossing):
        delta[crossing] = _fallback_normals(u[crossing], w[crossing])
        gap[crossing] = 1.0
        n = delta / gap[:, None]
        gap[crossing] = 0.0
    else:
        n = delta / gap[:, None]
    ca += n * ra[:, None]
    cb -= n * rb[:, None]
    gap -= ra
    gap -= rb
    return gap, ca, cb, n


def _fallback_normals(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """A unit normal for segments that cross: across both directions, else across ``u``."""
    n = np.cross(u, w)
    for i in np.flatnonzero(np.einsum("ij,ij->i", n, n) < 1e-24):
        helper = np.eye(3)[int(np.argmin(np.abs(u[i])))]
        n[i] = np.cross(u[i], helper)
    return n / np.linalg.norm(n, axis=1)[:, None]


def capsule_plane(
    p0: np.ndarray, p1: np.ndarray, r: np.ndarray, origin: np.ndarray, normal: np.ndarray
) -> Arrays:
    """``d, pa, pb, n`` of capsules and planes (the solid half-space is below ``normal``).

    The witness point is the segment's end nearer the plane (the middle when both are as
    near, so a level capsule's witness does not jump from end to end).
    """
    h0 = _dot(p0 - origin, normal)
    h1 = _dot(p1 - origin, normal)
    level = np.abs(h0 - h1) < 1e-9
    nearest = np.where((h0 <= h1)[:, None], p0, p1)
    nearest = np.where(level[:, None], 0.5 * (p0 + p1), nearest)
    height = np.minimum(h0, h1)
    pa = nearest - r[:, None] * normal
    pb = nearest - height[:, None] * normal
    return height - r, pa, pb, -normal


def point_box_gap(
    points: np.ndarray, centre: np.ndarray, rotation: np.ndarray, half: np.ndarray
) -> np.ndarray:
    """Distance of points to boxes (0 inside): ``rotation`` is (m × 3 × 3), ``half`` (m × 3)."""
    local = np.einsum("mji,mj->mi", rotation, points - centre)
    excess = np.maximum(np.abs(local) - half, 0.0)
    return np.sqrt(_dot(excess, excess))


def coal_distance(
    shape_a: Any,
    pose_a: Any,
    shape_b: Any,
    pose_b: Any,
    request: Any,
    result: Any,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``d, pa, pb, n`` of two coal shapes at ``coal.Transform3s`` poses (one pair)."""
    import coal

    result.clear()
    d = coal.distance(shape_a, pose_a, shape_b, pose_b, request, result)
    pa = np.array(result.getNearestPoint1())
    pb = np.array(result.getNearestPoint2())
    n = np.array(result.normal)
    norm = float(np.linalg.norm(n))
    if norm < 1e-12:  # coal leaves no normal: the witness points give it
        delta = pb - pa
        norm = float(np.linalg.norm(delta))
        n = delta if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
        norm = norm if norm > 1e-12 else 1.0
    return float(d), pa, pb, n / norm
