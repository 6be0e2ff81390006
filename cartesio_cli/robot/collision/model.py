"""Capsules on a robot's Pinocchio model, and the default pair list.

:func:`capsule_model` fits (or reads from the cache) one capsule per link and returns a
:class:`CapsuleModel`: the capsules in their joints' frames, the joints' placements read
through one strided NumPy view of Pinocchio's ``data.oMi`` (its SE3 elements are 12
contiguous doubles, checked at construction, with a copying fallback), and the pairs worth
checking. :mod:`.query` answers, per tick, which pairs are near.

Default pair list (:meth:`CapsuleModel.default_pairs`): every pair of links with a capsule,
minus the pairs on one rigid body (same Pinocchio joint), adjacent links (their joints are
parent and child: the links meet at that joint), the SRDF's ``disable_collisions`` pairs, and
the pairs whose distance never came below ``influence + SAMPLING_MARGIN`` over
:data:`SAMPLES` configurations drawn uniformly within the joint limits (NumPy generator
seeded with :data:`SEED`; continuous and unlimited joints over [−π, π]). The sampled minima
are cached, so another influence distance needs no new sampling.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.errors import CartesioError
from cartesio_cli.robot.collision import cache
from cartesio_cli.robot.collision.distance import capsule_capsule, lengthen
from cartesio_cli.robot.collision.fitting import Capsule, fit_capsule, link_geometry
from cartesio_cli.robot.contact_pads import ContactPad, contact_pads
from cartesio_cli.robot.model import RobotModel

#: Random joint configurations sampled for the default pair list, and the generator's seed.
SAMPLES = 4000
SEED = 0
#: A pair is kept if it came this close to the influence distance in the samples (m): the
#: sampled minimum over-estimates the true one.
SAMPLING_MARGIN = 0.05
#: Version of the fitting and sampling algorithms (part of the cache keys).
FIT_VERSION = "capsule-fit/1"
SAMPLE_VERSION = "pair-sampling/1"
#: Bytes between two SE3 elements of Pinocchio's ``data.oMi`` (rotation then translation).
SE3_BYTES = 12 * 8


# --------------------------------------------------------------------------- poses


def placements_view(data: Any, njoints: int) -> np.ndarray | None:
    """``data.oMi`` as one (njoints × 4 × 3) view: rows 0–2 the rotation's columns, row 3
    the translation; ``None`` if the elements are not laid out contiguously as expected."""
    first = data.oMi[0].rotation
    if first.dtype != np.float64 or first.strides != (8, 24):
        return None
    base = first.__array_interface__["data"][0]
    for j in range(njoints):
        rotation, translation = data.oMi[j].rotation, data.oMi[j].translation
        if (
            rotation.__array_interface__["data"][0] != base + j * SE3_BYTES
            or translation.__array_interface__["data"][0] != base + j * SE3_BYTES + 72
        ):
            return None
    view = np.lib.stride_tricks.as_strided(
        first, shape=(njoints, 4, 3), strides=(SE3_BYTES, 24, 8), writeable=False
    )
    for j in range(njoints):
        placement = data.oMi[j]
        if not (
            np.array_equal(view[j, :3], placement.rotation.T)
            and np.array_equal(view[j, 3], placement.translation)
        ):
            return None
    return view


class JointPlacements:
    """The world placements of every joint, as (njoints × 4 × 3) ``[Rᵀ; t]`` blocks: a point
    ``x`` of joint ``j``'s frame is at ``[x, 1] @ blocks[j]`` in the world."""

    def __init__(self, model: pin.Model, data: Any) -> None:
        self.data, self.njoints = data, model.njoints
        self._view = placements_view(data, model.njoints)
        self._copy = np.zeros((model.njoints, 4, 3))

    @property
    def zero_copy(self) -> bool:
        """Whether the blocks are a view of Pinocchio's memory (no copy per read)."""
        return self._view is not None

    def blocks(self) -> np.ndarray:
        """The current blocks (a view: valid until the next kinematics update)."""
        if self._view is not None:
            return self._view
        for j in range(self.njoints):  # the fallback: one copy per joint
            placement = self.data.oMi[j]
            self._copy[j, :3] = placement.rotation.T
            self._copy[j, 3] = placement.translation
        return self._copy


# --------------------------------------------------------------------------- the model


@dataclass
class CapsuleModel:
    """One capsule per link of ``robot``, in its joint's frame.

    ``links[i]`` has its segment ends ``local[i]`` (2 × 4, homogeneous, joint frame), radius
    ``radius[i]``, on joint ``joint[i]``. ``supports[j]`` is 1 on the velocity entries that
    move joint ``j`` (0 for the universe). ``sources[link]`` says where its geometry came from.
    """

    robot: RobotModel
    links: list[str]
    joint: np.ndarray
    local: np.ndarray
    radius: np.ndarray
    sources: dict[str, str]
    disabled: set[frozenset[str]]
    cache_file: Path
    sample_key: str
    supports: np.ndarray = field(init=False)
    placements: JointPlacements = field(init=False)
    _sampled: dict[str, float] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        model = self.robot.model
        self.index = {name: i for i, name in enumerate(self.links)}
        self.supports = np.zeros((model.njoints, self.robot.nv))
        for j in range(1, model.njoints):
            for ancestor in model.supports[j]:
                joint = model.joints[ancestor]
                if ancestor > 0:
                    self.supports[j, joint.idx_v : joint.idx_v + joint.nv] = 1.0
        self.placements = JointPlacements(model, self.robot.data)

    # ------------------------------------------------------------------ pairs
    def capsule(self, link: str) -> Capsule:
        """The capsule of ``link`` in the link's own frame."""
        i = self.index[link]
        frame = self.robot.model.frames[self.robot.model.getFrameId(link)]
        back = frame.placement.inverse()
        a, b = (back.act(self.local[i, k, :3]) for k in (0, 1))
        return Capsule(tuple(a), tuple(b), float(self.radius[i]))

    def moves(self, i: int) -> bool:
        """Whether capsule ``i`` moves in the world (some joint moves its link)."""
        return bool(self.supports[self.joint[i]].any())

    def structural_reason(self, i: int, j: int) -> str | None:
        """Why pair ``(i, j)`` is never checked, or None: one rigid body, adjacent links,
        disabled in the SRDF, or neither moving."""
        ji, jj = int(self.joint[i]), int(self.joint[j])
        parents = self.robot.model.parents
        if ji == jj:
            return "on one rigid body"
        if parents[ji] == jj or parents[jj] == ji:
            return "adjacent links"
        if frozenset((self.links[i], self.links[j])) in self.disabled:
            return "disabled in the SRDF"
        return None

    def candidate_pairs(self) -> list[tuple[int, int]]:
        """Every pair of capsules not excluded by :meth:`structural_reason`."""
        n = len(self.links)
        return [
            (i, j)
            for i in range(n)
            for j in range(i + 1, n)
            if self.structural_reason(i, j) is None
        ]

    def sampled_minima(self) -> dict[str, float]:
        """Per candidate pair (``"a|b"``), the smallest distance over the joint samples."""
        if self._sampled is None:
            entry = cache.cached(self.cache_file, self.sample_key, self._sample)
            self._sampled = {str(k): float(v) for k, v in entry["minimum"].items()}
        return self._sampled

    def default_pairs(self, influence: float) -> list[tuple[int, int]]:
        """The default pair list for influence distance ``influence`` (module docstring)."""
        minima = self.sampled_minima()
        reach = influence + SAMPLING_MARGIN
        return [
            (i, j)
            for i, j in self.candidate_pairs()
            if minima.get(pair_key(self.links[i], self.links[j]), -math.inf) < reach
        ]

    def distances_at(self, q: np.ndarray, pairs: list[tuple[int, int]]) -> np.ndarray:
        """The capsule distances of ``pairs`` at configuration ``q`` (the robot's own state
        is left alone)."""
        data = self.robot.model.createData()
        pin.forwardKinematics(self.robot.model, data, q)
        segments = self.segments(JointPlacements(self.robot.model, data).blocks())
        i = np.array([p for p, _ in pairs], dtype=int)
        j = np.array([p for _, p in pairs], dtype=int)
        d, _, _, _ = capsule_capsule(
            segments[i, 0], segments[i, 1], self.radius[i], segments[j, 0], segments[j, 1],
            self.radius[j],
        )  # fmt: skip
        return d

    def _sample(self) -> dict[str, Any]:
        pairs = self.candidate_pairs()
        minimum = sampled_minimum_distances(self, pairs, SAMPLES, SEED)
        return {
            "samples": SAMPLES,
            "seed": SEED,
            "minimum": {
                pair_key(self.links[i], self.links[j]): round(float(d), 6)
                for (i, j), d in zip(pairs, minimum, strict=True)
            },
        }

    # ------------------------------------------------------------------ geometry
    def segments(self, blocks: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """World segment ends (n × 2 × 3) of every capsule for the placement ``blocks``."""
        return np.matmul(self.local, blocks[self.joint], out=out)


def pair_key(a: str, b: str) -> str:
    """The cache's name of an unordered link pair."""
    return "|".join(sorted((a, b)))


def random_configurations(robot: RobotModel, n: int, seed: int) -> np.ndarray:
    """``n`` configurations (n × nq) uniform within the joint limits; continuous and
    unlimited joints over [−π, π]; the floating base at the origin."""
    model = robot.model
    rng = np.random.default_rng(seed)
    q = np.tile(pin.neutral(model), (n, 1))
    lower = dict(zip(robot.limited_v.tolist(), robot.q_lower[robot.limited_v], strict=True))
    upper = dict(zip(robot.limited_v.tolist(), robot.q_upper[robot.limited_v], strict=True))
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.nv != 1:
            continue  # the floating base (and ball joints) stay neutral
        iv, iq = joint.idx_v, joint.idx_q
        lo, hi = lower.get(iv, -math.pi), upper.get(iv, math.pi)
        angle = rng.uniform(lo, hi, size=n)
        if joint.nq == 1:
            q[:, iq] = angle
        else:  # continuous joint: (cos, sin)
            q[:, iq], q[:, iq + 1] = np.cos(angle), np.sin(angle)
    return q


def sampled_minimum_distances(
    model: CapsuleModel, pairs: list[tuple[int, int]], n: int, seed: int, chunk: int = 200
) -> np.ndarray:
    """Per pair, the smallest capsule distance over ``n`` random configurations."""
    robot = robot_model = model.robot
    data = robot_model.model.createData()
    placements = JointPlacements(robot.model, data)
    configurations = random_configurations(robot, n, seed)
    first = np.array([i for i, _ in pairs], dtype=int)
    second = np.array([j for _, j in pairs], dtype=int)
    best = np.full(len(pairs), np.inf)
    if not pairs:
        return best
    for start in range(0, n, chunk):
        batch = configurations[start : start + chunk]
        segments = np.empty((len(batch), len(model.links), 2, 3))
        for k, q in enumerate(batch):
            pin.forwardKinematics(robot.model, data, q)
            model.segments(placements.blocks(), out=segments[k])
        a, b = segments[:, first].reshape(-1, 2, 3), segments[:, second].reshape(-1, 2, 3)
        ra = np.tile(model.radius[first], len(batch))
        rb = np.tile(model.radius[second], len(batch))
        d, _, _, _ = capsule_capsule(a[:, 0], a[:, 1], ra, b[:, 0], b[:, 1], rb)
        np.minimum(best, d.reshape(len(batch), -1).min(axis=0), out=best)
    return best


def srdf_disabled_pairs(path: Path | None) -> set[frozenset[str]]:
    """The ``<disable_collisions link1= link2=>`` pairs of an SRDF (none without a file)."""
    if path is None:
        return set()
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise CartesioError(f"cannot read SRDF: {exc}", file=path) from None
    return {
        frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")
    }


def _fit_entry(urdf: Path, pads: Sequence[ContactPad] = ()) -> dict[str, Any]:
    capsules: dict[str, Any] = {}
    for link, (balls, source) in link_geometry(urdf, pads).items():
        capsule = fit_capsule(balls)
        capsules[link] = {
            "a": [round(x, 7) for x in capsule.a],
            "b": [round(x, 7) for x in capsule.b],
            # rounded up, so that the capsule still encloses the geometry
            "radius": math.ceil(capsule.radius * 1e7) / 1e7,
            "source": source,
        }
    return {"capsules": capsules}


def _mesh_files(urdf: Path) -> list[tuple[str, Path]]:
    """The URDF's mesh files: ``(URI as written, resolved path)``."""
    from cartesio_cli.robot.resources import resolve_uri

    found = []
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError):
        return []
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename", "")
        try:
            found.append((uri, resolve_uri(uri, urdf.parent)))
        except CartesioError:
            continue  # named when the geometry is read
    return found


def capsule_model(
    robot: RobotModel,
    collision_urdf: Path | None = None,
    collision_srdf: Path | None = None,
    cache_next_to: Path | None = None,
) -> CapsuleModel:
    """The capsules of ``robot``'s links, fitted to ``collision_urdf``'s geometry (default: the
    robot's URDF) and cached (see :mod:`.cache`: next to ``cache_next_to``, by default the
    robot file, else the URDF). Pairs disabled in the robot's SRDF or ``collision_srdf`` are
    never checked. A link of the collision URDF the robot does not have is an error."""
    config = robot.config
    urdf = collision_urdf or config.urdf
    try:
        urdf_text = urdf.read_bytes()
    except OSError as exc:
        raise CartesioError(f"cannot read URDF: {exc}", file=urdf) from None
    try:
        pads = contact_pads(config.mujoco)  # MuJoCo collides them: they must be enclosed
    except CartesioError as exc:
        raise exc.located(file=config.source) from None
    pad_part = [repr(pads)] if pads else []  # robots without pads keep their cached fit
    geometry_key = cache.content_key(
        FIT_VERSION, urdf_text, cache.file_sizes(_mesh_files(urdf)), *pad_part
    )
    path = cache.cache_path(cache_next_to or config.source or urdf)
    entry = cache.cached(path, "capsules:" + geometry_key, lambda: _fit_entry(urdf, pads))
    model = robot.model
    links, joints, local, radii, sources = [], [], [], [], {}
    for link, capsule in entry["capsules"].items():
        if not model.existFrame(link):
            from cartesio_cli.errors import unknown_name_error

            raise unknown_name_error(
                "link", link, robot.frame_names, file=urdf, key="collision geometry"
            )
        frame = model.frames[model.getFrameId(link)]
        ends = [frame.placement.act(np.asarray(capsule[k], dtype=float)) for k in ("a", "b")]
        links.append(link)
        joints.append(int(frame.parentJoint))
        local.append(ends)
        radii.append(float(capsule["radius"]))
        sources[link] = str(capsule["source"])
    stretched = lengthen(np.array(local, dtype=float).reshape(-1, 2, 3))
    homogeneous = np.concatenate([stretched, np.ones((len(links), 2, 1))], axis=2)
    disabled = srdf_disabled_pairs(config.srdf) | srdf_disabled_pairs(collision_srdf)
    limits = robot.q_lower.tobytes() + robot.q_upper.tobytes()
    sample_key = cache.content_key(
        SAMPLE_VERSION,
        geometry_key,
        "\n".join(model.names),
        np.asarray(model.parents, dtype=np.int64).tobytes(),
        limits,
        f"{SAMPLES}:{SEED}",
        repr(sorted(links)),
    )
    return CapsuleModel(
        robot,
        links,
        np.array(joints, dtype=int),
        homogeneous,
        np.array(radii, dtype=float),
        sources,
        disabled,
        path,
        "samples:" + sample_key,
    )
