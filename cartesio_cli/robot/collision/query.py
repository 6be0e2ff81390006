"""The per-tick query: which pairs are near, their witness points, their distance Jacobians.

:class:`CollisionQuery` takes a :class:`~.model.CapsuleModel`, a pair list, the links to
check against the environment and the :class:`Obstacle` s, and each tick finds the pairs
closer than the influence distance (at most ``max_pairs``, the closest: an
:class:`ActivePairs`) and the rows ``ḋ = J v`` of their distances.

Speed (NumPy only, no per-pair Python loop but for boxes and cylinders):

* the ends of every capsule are one batched product of their homogeneous joint-frame ends
  with their joints' ``[Rᵀ; t]`` placement blocks (a view of Pinocchio's memory);
* a Verlet list: the candidate pairs are those whose bounding spheres came within
  ``influence + SKIN`` at the last rebuild; the list is rebuilt when some sphere centre has
  moved more than ``SKIN / 2`` since, so a pair outside it cannot be within ``influence``;
* the exact segment–segment kernel (:func:`.distance.closest_parameters`) on the candidates;
* the distance rows of the active pairs from one product with Pinocchio's world-frame joint
  Jacobian columns ``data.J``, masked by each link's supporting joints.

Spheres and capsules of the environment join the capsule–capsule kernel as capsules fixed to
the universe (joint 0), planes have their own kernel, boxes and cylinders go through coal for
the pairs an oriented-box test keeps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cartesio_cli.robot.collision.distance import (
    PARALLEL,
    TOUCHING,
    capsule_plane,
    coal_distance,
    lengthen,
    point_box_gap,
)
from cartesio_cli.robot.collision.model import CapsuleModel

#: Verlet skin (m): candidates are the pairs within ``influence + SKIN`` at the last rebuild.
SKIN = 0.05
#: The Gram entries u·u, w·w, u·w, u·r, w·r of a pair's vectors (u, w, r) = (0, 1, 2).
_GRAM_LEFT = np.array([0, 1, 0, 0, 1])
_GRAM_RIGHT = np.array([0, 1, 1, 2, 2])
#: Cyclic coordinate shifts for the cross product (x → y → z → x).
_NEXT = np.array([1, 2, 0])
_AFTER = np.array([2, 0, 1])


@dataclass(frozen=True)
class Obstacle:
    """A fixed shape of the environment, in the world.

    ``kind``: ``box`` (``size`` = full extents), ``sphere`` (``radius``), ``capsule`` and
    ``cylinder`` (``radius``, ``length`` along the local z axis, centred), ``plane`` (the
    solid half-space below the local x–y plane: the normal is the local z axis).
    """

    name: str
    kind: str
    position: tuple[float, ...] = (0.0, 0.0, 0.0)
    rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    size: tuple[float, ...] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0

    @property
    def axis(self) -> np.ndarray:
        """The local z axis in the world (a capsule's axis, a plane's normal)."""
        return np.asarray(self.rotation, dtype=float)[:, 2]


def _segment(obstacle: Obstacle) -> np.ndarray:
    """The ends (2 × 3) of a sphere's (a point) or a capsule's axis segment."""
    centre, axis = np.asarray(obstacle.position, dtype=float), obstacle.axis
    half = 0.5 * obstacle.length if obstacle.kind == "capsule" else 0.0
    return np.array([centre - half * axis, centre + half * axis])


@dataclass
class ActivePairs:
    """The pairs found by :meth:`CollisionQuery.update`, in no particular order (see
    :meth:`closest_first`): the first ``count`` entries are valid. Distances are signed
    (negative: overlapping); witness points are on the surfaces; ``normal`` is the unit vector
    from ``a`` to ``b`` and ``moment`` is ``p_a × n`` (``= p_b × n``: the witnesses lie on
    one line along ``n``); ``labels[pair[k]]`` is ``(link, link or obstacle)``.

    Vectors are stored coordinate first (``points_a`` is 3 × size); ``point_a`` & co. are
    the (size × 3) views. ``spatial`` stacks ``[normal; moment]`` (6 × size).
    """

    count: int
    distance: np.ndarray
    points_a: np.ndarray
    spatial: np.ndarray
    joint_a: np.ndarray
    joint_b: np.ndarray
    pair: np.ndarray
    labels: list[tuple[str, str]]

    @classmethod
    def empty(cls, size: int) -> ActivePairs:
        """Buffers for at most ``size`` pairs."""
        zi = np.zeros(size, dtype=int)
        return cls(
            0,
            np.zeros(size),
            np.zeros((3, size)),
            np.zeros((6, size)),
            zi,
            zi.copy(),
            zi.copy(),
            [],
        )

    @property
    def point_a(self) -> np.ndarray:
        """Witness points on the first shapes (size × 3)."""
        return self.points_a.T

    @property
    def point_b(self) -> np.ndarray:
        """Witness points on the second shapes (size × 3): ``p_a + d n``."""
        return self.point_a + self.distance[:, None] * self.normal

    @property
    def normal(self) -> np.ndarray:
        """Unit normals from ``a`` to ``b`` (size × 3)."""
        return self.spatial[:3].T

    @property
    def moment(self) -> np.ndarray:
        """``p_a × n`` (size × 3)."""
        return self.spatial[3:].T

    def names(self) -> list[tuple[str, str]]:
        """The ``(a, b)`` names of the active pairs, in their order."""
        return [self.labels[int(k)] for k in self.pair[: self.count]]

    def closest_first(self) -> np.ndarray:
        """Indices of the active pairs sorted by distance."""
        return np.argsort(self.distance[: self.count], kind="stable")


class CollisionQuery:
    """Each tick: the pairs closer than ``influence`` (at most ``max_pairs``: the closest);
    see the module docstring. ``pairs`` are capsule index pairs of ``model``, ``env_links``
    the capsules checked against ``obstacles``."""

    def __init__(
        self,
        model: CapsuleModel,
        pairs: list[tuple[int, int]],
        env_links: list[int],
        obstacles: list[Obstacle],
        influence: float,
        max_pairs: int,
    ) -> None:
        self.model = model
        self.influence = float(influence)
        self.max_pairs = int(max_pairs)
        self.active = ActivePairs.empty(self.max_pairs)
        self.rebuilds = 0  # Verlet-list rebuilds so far
        self._self_pairs = list(pairs)
        self._env_links = list(env_links)
        self._coal_capsules: dict[int, Any] = {}  # robot capsule index -> coal shape
        self._coal_frames: dict[int, np.ndarray] = {}  # ... and its frame in its joint's
        self.set_obstacles(obstacles)

    # ------------------------------------------------------------------ setup
    def set_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Replace the environment (rebuilds the pair matrices: not for every tick)."""
        model, links = self.model, self.model.links
        self.obstacles = list(obstacles)
        n = len(links)
        ends = [model.local[:, :, :3]]
        joint = [model.joint]
        radius = [model.radius]
        labels = [(links[i], links[j]) for i, j in self._self_pairs]
        first = [i for i, _ in self._self_pairs]
        second = [j for _, j in self._self_pairs]
        planes: list[tuple[int, Obstacle]] = []
        coal_pairs: list[tuple[int, Obstacle]] = []
        for obstacle in self.obstacles:
            if obstacle.kind in ("sphere", "capsule"):
                ends.append(lengthen(np.array([_segment(obstacle)])))
                joint.append(np.zeros(1, dtype=int))
                radius.append(np.array([obstacle.radius]))
                for i in self._env_links:
                    first.append(i)
                    second.append(n)
                    labels.append((links[i], obstacle.name))
                n += 1
            elif obstacle.kind == "plane":
                planes += [(i, obstacle) for i in self._env_links]
            else:
                coal_pairs += [(i, obstacle) for i in self._env_links]
        all_ends = np.concatenate(ends)
        self._joint = np.concatenate(joint)
        self._radius = np.concatenate(radius)
        half_length = 0.5 * np.linalg.norm(all_ends[:, 1] - all_ends[:, 0], axis=1)
        self._bound = half_length + self._radius  # bounding-sphere radius of each capsule
        self._first = np.array(first, dtype=int)
        self._second = np.array(second, dtype=int)
        self._pair_bound = self._bound[self._first] + self._bound[self._second]
        self.labels = labels
        self._setup_planes(planes, len(labels))
        self._setup_coal(coal_pairs, len(labels) + len(planes))
        self.labels += [(links[i], o.name) for i, o in planes]
        self.labels += [(links[i], o.name) for i, o in coal_pairs]
        # Structure of arrays (coordinate first, capsule last): NumPy's inner loops then run
        # over capsules, not over 3 coordinates.
        self._local = np.ascontiguousarray(all_ends.transpose(2, 1, 0))  # (3 coords, 2 ends, n)
        self._blocks = np.zeros((3, 4, model.robot.model.njoints))  # [Rᵀ; t] transposed
        self._ends = np.zeros((3, 2, n))
        self._scratch_ends = np.zeros((3, 2, n))
        self._centres = np.zeros((3, n))
        self._drift_buffer = np.zeros((3, n))
        self._reference: np.ndarray | None = None  # centres at the last Verlet rebuild
        self._drift = SKIN / (2.0 * np.sqrt(3.0))  # largest coordinate move of a centre
        self._candidates = np.zeros(0, dtype=int)

    def move_obstacles(self, obstacles: list[Obstacle]) -> bool:
        """Take new poses of the same obstacles (same names, shapes and order) without a
        rebuild; False (nothing changed) if they are not the same, then use
        :meth:`set_obstacles`."""
        same = [
            (old.name, old.kind, old.size, old.radius, old.length)
            == (new.name, new.kind, new.size, new.radius, new.length)
            for old, new in zip(self.obstacles, obstacles, strict=False)
        ]
        if len(obstacles) != len(self.obstacles) or not all(same):
            return False
        capsule = len(self.model.links)
        plane_rows = np.arange(len(self._plane_capsule)).reshape(-1, len(self._env_links) or 1)
        coal_rows = np.arange(len(self._coal_capsule)).reshape(-1, len(self._env_links) or 1)
        planes = coals = 0
        for old, new in zip(self.obstacles, obstacles, strict=True):
            if new.kind in ("sphere", "capsule"):
                if new != old:
                    ends = lengthen(np.array([_segment(new)]))[0]  # (2 ends, 3)
                    self._local[:, :, capsule] = ends.T
                capsule += 1
            elif new.kind == "plane":
                if new != old and self._env_links:
                    self._plane_origin[plane_rows[planes]] = new.position
                    self._plane_normal[plane_rows[planes]] = new.axis
                planes += 1
            else:
                if new != old and self._env_links:
                    self._move_coal(coal_rows[coals], new)
                coals += 1
        self.obstacles = list(obstacles)
        return True

    def _move_coal(self, rows: Any, obstacle: Obstacle) -> None:
        import coal

        rotation = np.asarray(obstacle.rotation, dtype=float)
        position = np.asarray(obstacle.position, dtype=float)
        for k in rows:
            self._coal_obstacle[k] = (
                self._coal_obstacle[k][0],
                coal.Transform3s(rotation, position),
            )
        self._coal_centre[rows] = position
        self._coal_rotation[rows] = rotation

    def _setup_planes(self, planes: list[tuple[int, Obstacle]], offset: int) -> None:
        self._plane_capsule = np.array([i for i, _ in planes], dtype=int)
        self._plane_origin = np.array([o.position for _, o in planes], dtype=float).reshape(-1, 3)
        self._plane_normal = np.array([o.axis for _, o in planes], dtype=float).reshape(-1, 3)
        self._plane_labels = np.arange(offset, offset + len(planes))

    def _setup_coal(self, pairs: list[tuple[int, Obstacle]], offset: int) -> None:
        self._coal_capsule = np.array([i for i, _ in pairs], dtype=int)
        self._coal_labels = np.arange(offset, offset + len(pairs))
        if not pairs:
            return
        import coal

        def shape(o: Obstacle) -> Any:
            return coal.Box(*o.size) if o.kind == "box" else coal.Cylinder(o.radius, o.length)

        shapes = {o.name: shape(o) for _, o in pairs}
        self._coal_obstacle = [
            (
                shapes[o.name],
                coal.Transform3s(np.asarray(o.rotation, dtype=float), np.asarray(o.position)),
            )
            for _, o in pairs
        ]
        # The broadphase: an oriented box around each obstacle (the box itself, or the box
        # around a cylinder), against each capsule's bounding sphere.
        self._coal_centre = np.array([o.position for _, o in pairs], dtype=float)
        self._coal_rotation = np.array([o.rotation for _, o in pairs], dtype=float)
        self._coal_half = np.array(
            [
                np.multiply(o.size, 0.5) if o.kind == "box" else (o.radius, o.radius, o.length / 2)
                for _, o in pairs
            ],
            dtype=float,
        )
        # The robot's capsules as coal shapes: they never change, so they are made once (a
        # run-time obstacle added or moved must not cost milliseconds).
        for i in set(self._coal_capsule.tolist()) - set(self._coal_capsules):
            self._coal_capsules[i], self._coal_frames[i] = self._coal_capsule_of(i)
        self._coal_request = coal.DistanceRequest()
        self._coal_result = coal.DistanceResult()

    def _coal_capsule_of(self, i: int) -> tuple[Any, np.ndarray]:
        """Capsule ``i`` as a coal shape and the ``[Rᵀ; t]`` of its own frame (z along the
        segment) in its joint's frame."""
        import coal

        model = self.model
        a, b = model.local[i, 0, :3], model.local[i, 1, :3]
        axis = b - a
        length = float(np.linalg.norm(axis))
        z = axis / length
        x = np.cross(np.eye(3)[int(np.argmin(np.abs(z)))], z)
        x /= np.linalg.norm(x)
        frame = np.vstack([np.column_stack([x, np.cross(z, x), z]).T, 0.5 * (a + b)])
        return coal.Capsule(float(model.radius[i]), length), frame

    def _rebuild(self, centres: np.ndarray) -> None:
        """The Verlet list: the pairs whose bounding spheres are within influence + skin."""
        offset = centres[:, self._first] - centres[:, self._second]
        gap = np.sqrt((offset * offset).sum(axis=0)) - self._pair_bound
        self._candidates = k = np.flatnonzero(gap < self.influence + SKIN)
        self._cand_a, self._cand_b = self._first[k], self._second[k]
        self._ra = self._radius[self._cand_a]
        self._radii = self._ra + self._radius[self._cand_b]
        self._joint_a, self._joint_b = self._joint[self._cand_a], self._joint[self._cand_b]
        self._vectors = np.zeros((3, 3, k.size))  # u, w, p0 − q0 (vector, coordinate, pair)
        self._reference = centres.copy()
        self.rebuilds += 1

    # ------------------------------------------------------------------ per tick
    def update(self) -> ActivePairs:
        """Find this tick's active pairs (from the robot's current kinematics).

        NumPy's per-call cost dominates at these sizes: the code below keeps coordinates on
        the first axis (inner loops over pairs), calls ufuncs and array methods (not
        ``np.where``, ``np.clip``, ``np.einsum``) and writes into ``out=`` buffers.
        """
        np.copyto(self._blocks, self.model.placements.blocks().transpose(2, 1, 0))
        placed = self._blocks.take(self._joint, axis=2)  # (3, 4, n): each capsule's joint
        local, ends, scratch = self._local, self._ends, self._scratch_ends
        np.multiply(placed[:, 0:1], local[0], out=ends)  # R x + t, column by column
        ends += np.multiply(placed[:, 1:2], local[1], out=scratch)
        ends += np.multiply(placed[:, 2:3], local[2], out=scratch)
        ends += placed[:, 3:4]
        found: list[tuple[Any, ...]] = []
        if self._first.size:
            centres = np.add(ends[:, 0], ends[:, 1], out=self._centres)
            centres *= 0.5
            reference = self._reference
            if reference is None:
                self._rebuild(centres)
            else:
                drift = np.subtract(centres, reference, out=self._drift_buffer)
                if np.abs(drift, out=drift).max() > self._drift:
                    self._rebuild(centres)
            if self._candidates.size:
                found.append(self._capsule_pairs(ends))
        if self._plane_capsule.size or self._coal_capsule.size:
            rows = ends.transpose(2, 1, 0)  # (n, 2, 3) for the few-pair kernels
            if self._plane_capsule.size:
                i = self._plane_capsule
                d, pa, _, n = capsule_plane(
                    rows[i, 0], rows[i, 1], self._radius[i], self._plane_origin, self._plane_normal
                )
                zeros = np.zeros(i.size, dtype=int)
                found.append((d, pa.T, None, n.T, self._joint[i], zeros, self._plane_labels))
            if self._coal_capsule.size:
                found += self._coal_pairs(rows)
        return self._select(found)

    def _capsule_pairs(self, ends: np.ndarray) -> tuple[Any, ...]:
        """``d, pa, None, n`` (vectors as 3 × k), ``joint_a, joint_b, label`` of the Verlet
        list's pairs: :func:`.distance.closest_parameters` and :func:`.distance.capsule_capsule`
        on coordinate-first arrays."""
        a, b = ends.take(self._cand_a, axis=2), ends.take(self._cand_b, axis=2)  # (3, 2, k)
        p0, q0 = a[:, 0], b[:, 0]
        vectors = self._vectors
        u = np.subtract(a[:, 1], p0, out=vectors[0])
        w = np.subtract(b[:, 1], q0, out=vectors[1])
        np.subtract(p0, q0, out=vectors[2])
        products = vectors.take(_GRAM_LEFT, axis=0)
        products *= vectors.take(_GRAM_RIGHT, axis=0)
        a2, e, b2, c, f = products.sum(axis=1)  # u·u, w·w, u·w, u·r, w·r
        ae = a2 * e
        s = b2 * f
        s -= c * e
        denominator = ae * (1.0 + PARALLEL)  # > 0 even for parallel segments (then s ≈ 0/0)
        denominator -= b2 * b2
        s /= denominator
        np.minimum(np.maximum(s, 0.0, out=s), 1.0, out=s)
        t = b2 * s
        t += f
        t /= e
        s *= a2  # s re-solved where t is clamped: −c / a below 0, (b − c) / a above 1
        np.negative(c, out=s, where=t < 0.0)
        np.subtract(b2, c, out=s, where=t > 1.0)
        s /= a2
        np.minimum(np.maximum(s, 0.0, out=s), 1.0, out=s)
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
        ca = u * s
        ca += p0
        cb = w * t
        cb += q0
        delta = cb - ca
        gap = np.sqrt((delta * delta).sum(axis=0))
        if np.count_nonzero(gap < TOUCHING):
            crossing = gap < TOUCHING
            normals = np.cross(u[:, crossing].T, w[:, crossing].T)
            normals[np.linalg.norm(normals, axis=1) < 1e-12] = (0.0, 0.0, 1.0)
            delta[:, crossing] = (normals / np.linalg.norm(normals, axis=1)[:, None]).T
            gap[crossing] = 1.0
            n = delta / gap
            gap[crossing] = 0.0
        else:
            n = delta / gap
        ca += n * self._ra  # the witness on a's surface (b's is p_a + d n: not needed here)
        gap -= self._radii
        return gap, ca, None, n, self._joint_a, self._joint_b, self._candidates

    def _coal_pairs(self, ends: np.ndarray) -> list[tuple[Any, ...]]:
        import coal

        i = self._coal_capsule
        centre = 0.5 * (ends[i, 0] + ends[i, 1])
        blocks = self.model.placements.blocks()
        gap = point_box_gap(centre, self._coal_centre, self._coal_rotation, self._coal_half)
        near = np.flatnonzero(gap - self._bound[i] < self.influence)
        if not near.size:
            return []
        d = np.zeros(near.size)
        pa, pb, normals = (
            np.zeros((near.size, 3)),
            np.zeros((near.size, 3)),
            np.zeros((near.size, 3)),
        )
        for row, k in enumerate(near):
            c = int(i[k])
            block, own = blocks[self._joint[c]], self._coal_frames[c]
            rotation = block[:3].T @ own[:3].T
            position = own[3] @ block[:3] + block[3]
            shape, pose = self._coal_obstacle[k]
            d[row], pa[row], pb[row], normals[row] = coal_distance(
                self._coal_capsules[c],
                coal.Transform3s(rotation, position),
                shape,
                pose,
                self._coal_request,
                self._coal_result,
            )
        zeros = np.zeros(near.size, dtype=int)
        labels = self._coal_labels[near]
        return [(d, pa.T, None, normals.T, self._joint[i[near]], zeros, labels)]

    def _select(self, found: list[tuple[Any, ...]]) -> ActivePairs:
        active = self.active
        active.labels = self.labels
        if not found:
            active.count = 0
            return active
        if len(found) == 1:
            d, pa, _, n, ja, jb, label = found[0]
        else:
            d, pa, _, n, ja, jb, label = (
                np.concatenate(parts, axis=-1) if parts[0] is not None else None
                for parts in zip(*found, strict=True)
            )
        order = (d < self.influence).nonzero()[0]
        k = min(order.size, self.max_pairs)
        if k < order.size:  # the k closest (in no particular order: rows need none)
            order = order[d[order].argpartition(k - 1)[:k]]
        active.count = k
        d.take(order, out=active.distance[:k], mode="clip")
        point_a = pa.take(order, axis=1, out=active.points_a[:, :k], mode="clip")
        normal = n.take(order, axis=1, out=active.spatial[:3, :k], mode="clip")
        moment = point_a.take(_NEXT, axis=0, out=active.spatial[3:, :k], mode="clip")
        moment *= normal.take(_AFTER, axis=0)  # p × n = p' n'' − p'' n' (cyclic coordinates)
        moment -= point_a.take(_AFTER, axis=0) * normal.take(_NEXT, axis=0)
        ja.take(order, out=active.joint_a[:k], mode="clip")
        jb.take(order, out=active.joint_b[:k], mode="clip")
        label.take(order, out=active.pair[:k], mode="clip")
        return active

    def jacobian_rows(self, out: np.ndarray) -> np.ndarray:
        """``ḋ = J v`` rows of the active pairs into ``out[:count]`` (returned).

        Row ``k`` is ``nᵀ(J_b(p_b) − J_a(p_a))``. With Pinocchio's world-frame joint Jacobian
        columns ``(v_c, ω_c)`` (``data.J``), a point ``p`` of a link moves at
        ``v_c + ω_c × p`` per unit of velocity ``c``, whose component along ``n`` is
        ``[n; p × n] · (v_c, ω_c)``. The two witness points lie on one line along ``n``, so
        ``p_a × n = p_b × n`` and the row is ``[n; p_a × n]ᵀ data.J`` times the difference of
        the two links' joint masks (1 on the velocities that move the link; the universe,
        joint 0, has none, so an obstacle's row is ``−nᵀ J_a(p_a)``).
        """
        active, k = self.active, self.active.count
        rows = out[:k]
        if not k:
            return rows
        np.matmul(active.spatial[:, :k].T, self.model.robot.data.J, out=rows)
        supports = self.model.supports
        rows *= supports.take(active.joint_b[:k], axis=0) - supports.take(
            active.joint_a[:k], axis=0
        )
        return rows
