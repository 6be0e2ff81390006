"""Collision avoidance: a velocity-damper constraint shared by every level, and a soft task.

Both read CartesI/O's collision plugin keys (``libcartesio_collision_support.so``) unchanged —
``bound_scaling``, ``distance_threshold``, ``detection_threshold``, ``max_pairs``, ``pairs``,
``env_collision_links``, ``collision_urdf_path``, ``collision_srdf_path``, ``lib_name``
(ignored) — plus ``influence_distance``, ``whitelist``, ``blacklist``, ``obstacles`` and
``environment``. The geometry is one capsule per link (:mod:`cartesio_cli.robot.collision`).

Environment: the fixed objects of the robot file's and the stack's ``scene:`` (boxes; a table
is the box of its whole extent, floor to top) and the task's own ``environment`` shapes
(boxes, spheres, capsules, cylinders, planes), given to the constraint by the controller
(:meth:`CollisionAvoidance.use_scene`).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.robot.collision import CapsuleModel, CollisionQuery, Obstacle, capsule_model
from cartesio_cli.robot.model import RobotModel
from cartesio_cli.robot.resources import resolve_uri
from cartesio_cli.stack.problem import TaskSpec
from cartesio_cli.stack.registry import Key, Reference, TaskKind, TaskType
from cartesio_cli.stack.scene import SceneObject
from cartesio_cli.stack.shapes import obstacle_from_dict, rotation_of
from cartesio_cli.tasks.base import InequalityConstraint, Task, builtin_type

#: Smallest safety distance (m): at 0 the normal between touching shapes is undefined.
MIN_DISTANCE = 1e-4
#: Largest safety distance (m): beyond, a unit mistake (mm for m) more likely than a need.
MAX_DISTANCE = 1.0
#: Largest influence distance (m).
MAX_INFLUENCE = 2.0
#: Influence distance when none is given: the safety distance plus this (m).
DEFAULT_INFLUENCE_MARGIN = 0.05
#: Most rows a collision type may add to the QP.
MAX_PAIRS = 1000
#: A pair this close to its safety distance (m) blocks the motion: the solver is damped.
BLOCKING = 1e-3
#: A pair this close to its safety distance (m) is reported as held there.
HELD_MARGIN = 1e-4
#: Closest pairs a face is given to draw (witness segments).
WITNESSES_SHOWN = 20
#: Most entries of a pair or link list.
MAX_LIST = 10_000
_PATTERN = re.compile(r"[.*+?\[\](){}|^$\\]")
_ROS_FIND = re.compile(r"\$\((?:rospack\s+find|find)\s+([^)\s]+)\)")


# --------------------------------------------------------------------------- pure maths


def damper_lower_bounds(distance: np.ndarray, safety: float, gain: float) -> np.ndarray:
    """The velocity damper ``ḋ >= −gain · max(d − d_s, 0)`` (``gain = bound_scaling / dt``).

    Beyond the safety distance the bound lets the pair approach by the fraction
    ``bound_scaling`` of its margin per period; inside it, ``ḋ >= 0``: the pair may not come
    closer (CartesI/O's cap, so that ``v = 0`` always satisfies the rows).
    """
    margin = distance - safety
    np.maximum(margin, 0.0, out=margin)
    margin *= -gain
    return margin


def repulsion_errors(distance: np.ndarray, influence: float) -> np.ndarray:
    """The soft task's errors ``d_i − d``: the distance a pair lacks to the influence one."""
    return influence - distance


# --------------------------------------------------------------------------- key rules


def _distance(low: float, high: float, what: str) -> Any:
    def rule(value: Any, key: str) -> float:
        return rules.number(value, f"{key} ({what}, m)", low, high)

    return rule


def _optional_distance(value: Any, key: str) -> float | None:
    if value is None:
        return None
    return rules.number(value, f"{key} (m)", 0.0, MAX_INFLUENCE, low_open=True)


def _max_pairs(value: Any, key: str) -> int:
    return rules.integer(value, f"{key} (most simultaneously active pairs)", 1, MAX_PAIRS)


def _path(value: Any, key: str) -> str | None:
    if value is None:
        return None
    return rules.name(value, f"{key} (a file path)", max_length=4096)


def _link_entry(value: Any, what: str) -> str | tuple[str, str]:
    if isinstance(value, list | tuple):
        pair = rules.sequence(value, what, 2, 2)
        return (rules.name(pair[0], f"{what}[0]"), rules.name(pair[1], f"{what}[1]"))
    return rules.name(value, f"{what} (a link, a pattern or a [link, link] pair)")


def _entries(value: Any, key: str) -> list[str | tuple[str, str]] | None:
    if value is None:
        return None
    items = rules.sequence(value, key, 0, MAX_LIST)
    return [_link_entry(item, f"{key}[{i}]") for i, item in enumerate(items)]


def _pairs(value: Any, key: str) -> list[tuple[str, str]] | None:
    if value is None:
        return None
    items = rules.sequence(value, key, 1, MAX_LIST)
    out = []
    for i, item in enumerate(items):
        entry = _link_entry(item, f"{key}[{i}]")
        if not isinstance(entry, tuple):
            raise CartesioError(f"{key}[{i}] must be a [link, link] pair, got {rules.quote(item)}")
        out.append(entry)
    return out


def _links(value: Any, key: str) -> list[str] | None:
    if value is None:
        return None
    items = rules.sequence(value, key, 0, MAX_LIST)
    return [rules.name(item, f"{key}[{i}] (a link or a pattern)") for i, item in enumerate(items)]


def _names(value: Any, key: str) -> list[str] | None:
    if value is None:
        return None
    items = rules.sequence(value, key, 0, MAX_LIST)
    return [rules.name(item, f"{key}[{i}] (an object name)") for i, item in enumerate(items)]


def _environment(value: Any, key: str) -> list[Obstacle]:
    items = rules.sequence(value, key, 0, rules.MAX_ITEMS)
    shapes = [obstacle_from_dict(item, f"{key}[{i}]") for i, item in enumerate(items)]
    names = [s.name for s in shapes]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise CartesioError(f"duplicate environment shape names: {', '.join(duplicates)}")
    return shapes


def _check(spec: TaskSpec) -> None:
    p = spec.params
    if p["influence_distance"] is not None and p["detection_threshold"] is not None:
        raise spec.error(
            "give the influence distance once: 'influence_distance' or CartesI/O's "
            "'detection_threshold'",
            "detection_threshold",
        )
    key = "influence_distance" if p["influence_distance"] is not None else "detection_threshold"
    influence = p[key]
    safety = p["distance_threshold"]
    if influence is not None and not influence > safety + 1e-3:
        raise spec.error(
            f"{key} ({influence:g} m) must exceed distance_threshold ({safety:g} m) by at "
            "least 1 mm: pairs start being checked at the influence distance and must stop "
            "at the safety distance",
            key,
        )
    if p["pairs"] is not None and p["whitelist"] is not None:
        raise spec.error(
            "'pairs' lists every pair to check; 'whitelist' filters the default pairs: "
            "give one of them",
            "whitelist",
        )


# --------------------------------------------------------------------------- the shared part


def _expand_path(raw: str, spec: TaskSpec, key: str) -> Path:
    """A collision URDF/SRDF path: ``$(rospack find pkg)`` / ``$(find pkg)`` become
    ``package://pkg``, environment variables and ``~`` expand, a relative path is relative
    to the stack file."""
    text = os.path.expanduser(os.path.expandvars(_ROS_FIND.sub(r"package://\1", raw.strip())))
    base = spec.file.parent if spec.file is not None else Path.cwd()
    try:
        path = resolve_uri(text, base)
    except CartesioError as exc:
        raise spec.error(exc.message, key) from None
    if not path.is_file():
        raise spec.error(f"no such file: {path}", key)
    return path


class CollisionAvoidance:
    """The pair selection and per-tick query shared by the constraint and the task.

    Built from the spec's keys on a robot: the capsule model (fitted once, cached), the
    self-collision pairs (``pairs``, or the default pairs filtered by ``whitelist`` and
    ``blacklist``; pairs closer than the safety distance in the home posture are left out of
    the default list: their capsules overlap at rest), the links checked against the
    environment, and a :class:`~cartesio_cli.robot.collision.CollisionQuery`.
    """

    spec: TaskSpec
    robot: RobotModel
    label: str

    def _setup(self, spec: TaskSpec, robot: RobotModel) -> None:
        p = spec.params
        self.safety = float(p["distance_threshold"])
        influence = p["influence_distance"] or p["detection_threshold"]
        self.influence = float(
            influence if influence is not None else self.safety + DEFAULT_INFLUENCE_MARGIN
        )
        self.max_pairs = int(p["max_pairs"])
        self.bound_scaling = float(p["bound_scaling"])
        urdf = p["collision_urdf_path"]
        srdf = p["collision_srdf_path"]
        self.capsules: CapsuleModel = capsule_model(
            robot,
            _expand_path(urdf, spec, "collision_urdf_path") if urdf else None,
            _expand_path(srdf, spec, "collision_srdf_path") if srdf else None,
        )
        self.overlapping_at_home: list[tuple[str, str]] = []
        self.pairs = self._self_pairs()
        self.env_links = self._env_links()
        self.environment: list[Obstacle] = list(p["environment"])
        self.fixed_obstacles: list[Obstacle] = []  # the scene's and the environment's
        self.runtime_obstacles: list[Obstacle] = []  # added through the API
        self.obstacles: list[Obstacle] = []  # all of them
        self.query = CollisionQuery(
            self.capsules, self.pairs, self.env_links, [], self.influence, self.max_pairs
        )
        self._choose_obstacles([])

    # ------------------------------------------------------------------ names
    def _match(self, entry: str, key: str) -> list[int]:
        """Capsule indices named by a link name or a (full-match) regular expression."""
        links = self.capsules.links
        if entry in self.capsules.index:
            return [self.capsules.index[entry]]
        if _PATTERN.search(entry):
            try:
                pattern = re.compile(entry)
            except re.error as exc:
                raise self.spec.error(f"bad link pattern '{entry}': {exc}", key) from None
            found = [i for i, link in enumerate(links) if pattern.fullmatch(link)]
            if found:
                return found
            raise self.spec.error(f"pattern '{entry}' matches no link with geometry", key)
        if self.robot.has_frame(entry):
            shown = ", ".join(links[:8]) + (", ..." if len(links) > 8 else "")
            raise self.spec.error(
                f"link '{entry}' has no collision geometry (links with geometry: {shown})", key
            )
        raise self.spec.error(
            f"unknown link '{entry}'", key, suggestions=close_matches(entry, links)
        )

    def _pair_set(self, entries: list[Any], key: str) -> tuple[set[int], set[frozenset[int]]]:
        """The links and the pairs an entry list names."""
        links: set[int] = set()
        pairs: set[frozenset[int]] = set()
        for entry in entries:
            if isinstance(entry, tuple):
                for i in self._match(entry[0], key):
                    pairs.update(frozenset((i, j)) for j in self._match(entry[1], key) if j != i)
            else:
                links.update(self._match(entry, key))
        return links, pairs

    def _self_pairs(self) -> list[tuple[int, int]]:
        p, capsules = self.spec.params, self.capsules
        if p["pairs"] is not None:
            _, named = self._pair_set(p["pairs"], "pairs")
            chosen = sorted((min(pair), max(pair)) for pair in named)
            for i, j in chosen:
                if capsules.joint[i] == capsules.joint[j]:
                    raise self.spec.error(
                        f"links '{capsules.links[i]}' and '{capsules.links[j]}' are on one "
                        "rigid body: their distance never changes",
                        "pairs",
                    )
            return chosen
        chosen = capsules.default_pairs(self.influence)
        if chosen:
            at_home = capsules.distances_at(self.robot.q_home, chosen)
            self.overlapping_at_home = [
                (capsules.links[i], capsules.links[j])
                for (i, j), d in zip(chosen, at_home, strict=True)
                if d < self.safety
            ]
            chosen = [pair for pair, d in zip(chosen, at_home, strict=True) if d >= self.safety]
        if p["whitelist"] is not None:
            links, pairs = self._pair_set(p["whitelist"], "whitelist")
            chosen = [
                (i, j) for i, j in chosen if i in links or j in links or frozenset((i, j)) in pairs
            ]
        if p["blacklist"]:
            links, pairs = self._pair_set(p["blacklist"], "blacklist")
            chosen = [
                (i, j)
                for i, j in chosen
                if not (i in links or j in links or frozenset((i, j)) in pairs)
            ]
        return chosen

    def _env_links(self) -> list[int]:
        entries = self.spec.params["env_collision_links"]
        if entries is None:
            return [i for i in range(len(self.capsules.links)) if self.capsules.moves(i)]
        found: set[int] = set()
        for entry in entries:
            found.update(self._match(entry, "env_collision_links"))
        return sorted(found)

    # ------------------------------------------------------------------ environment
    def use_scene(self, objects: Sequence[SceneObject], source: Path | None = None) -> None:
        """Avoid the scene's fixed objects (or those named by ``obstacles``) and the
        ``environment`` shapes; a name in ``obstacles`` found in neither is an error."""
        self._choose_obstacles(objects, final=True)

    def _choose_obstacles(self, objects: Sequence[SceneObject], final: bool = False) -> None:
        wanted = self.spec.params["obstacles"]
        scene = {o.name: o for o in objects}
        own = {o.name: o for o in self.environment}
        clash = sorted(set(scene) & set(own))
        if clash:
            raise self.spec.error(
                f"environment shape names also used by scene objects: {', '.join(clash)}",
                "environment",
            )
        if wanted is None:
            chosen = [scene_obstacle(o) for o in objects if o.fixed] + list(self.environment)
        else:
            chosen = []
            for name in wanted:
                if name in own:
                    chosen.append(own[name])
                elif name in scene:
                    chosen.append(scene_obstacle(scene[name]))
                elif final:
                    raise self.spec.error(
                        f"unknown obstacle '{name}' (neither a scene: object nor an "
                        "environment: shape)",
                        "obstacles",
                        suggestions=close_matches(name, [*scene, *own]),
                    )
        self.fixed_obstacles = chosen
        self._update_query()

    def set_runtime_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Avoid these run-time obstacles too (``add_obstacle``…), unless the ``obstacles``
        key names what to avoid: then only the scene objects and shapes it lists."""
        self.runtime_obstacles = [] if self.spec.params["obstacles"] is not None else [*obstacles]
        self._update_query()

    def _update_query(self) -> None:
        self.obstacles = [*self.fixed_obstacles, *self.runtime_obstacles]
        if not self.query.move_obstacles(self.obstacles):  # moved only: no rebuild
            self.query.set_obstacles(self.obstacles)

    # ------------------------------------------------------------------ reports
    def active_pairs(self) -> list[tuple[str, str, float]]:
        """The pairs found at the last tick, closest first: ``(a, b, distance)``."""
        active = self.query.active
        names = active.names()
        return [(*names[k], float(active.distance[k])) for k in active.closest_first()]

    def witnesses(self, most: int = WITNESSES_SHOWN) -> list[dict[str, Any]]:
        """The ``most`` closest pairs of the last tick, for faces that draw them: link
        names, signed distance (m), the witness points on both surfaces (world) and whether
        the pair is held at the safety distance."""
        active = self.query.active
        names = active.names()
        a, b = active.point_a, active.point_b
        return [
            {
                "a": names[k][0],
                "b": names[k][1],
                "distance": float(active.distance[k]),
                "point_a": [float(x) for x in a[k]],
                "point_b": [float(x) for x in b[k]],
                "held": bool(active.distance[k] <= self.safety + HELD_MARGIN),
            }
            for k in active.closest_first()[:most]
        ]

    def safety_status(self) -> str | None:
        """Says how many pairs are near and which is closest, while any is within the
        influence distance."""
        active = self.query.active
        if active.count == 0:
            return None
        k = int(active.closest_first()[0])
        a, b = active.names()[k]
        held = int(np.count_nonzero(active.distance[: active.count] <= self.safety + HELD_MARGIN))
        near = f"{active.count} pair{'s' if active.count > 1 else ''} near"
        at_limit = f", {held} at the safety distance" if held else ""
        distance_mm = 1e3 * float(active.distance[k])
        return f"{self.label}: {near}{at_limit}, closest {a}–{b} at {distance_mm:.0f} mm"


def scene_obstacle(obj: SceneObject) -> Obstacle:
    """A scene object as an obstacle: a box at its centre; a table as the box of its whole
    extent (floor to top: the space under a table top is not for the robot either)."""
    rotation = rotation_of(obj.quat)
    if obj.kind == "table":
        lift = np.asarray(rotation) @ np.array([0.0, 0.0, obj.size[2] / 2])
        centre = tuple(float(c) for c in np.add(obj.pos, lift))
        return Obstacle(obj.name, "box", centre, rotation, obj.size)
    return Obstacle(obj.name, "box", obj.pos, rotation, obj.size)


# --------------------------------------------------------------------------- the two types


class CollisionConstraint(CollisionAvoidance, InequalityConstraint):
    r"""Velocity damper on the distance of every pair closer than the influence distance.

    For a pair ``(a, b)`` at signed distance ``d`` with witness points ``p_a``, ``p_b`` on
    the two surfaces and unit normal ``n = (p_b − p_a)/‖p_b − p_a‖`` (from ``a`` to ``b``),
    the distance changes at ``ḋ = nᵀ (J_b(p_b) − J_a(p_a)) v`` — ``J_x(p)`` the linear
    Jacobian of the point ``p`` moving with link ``x`` (zero for an obstacle); the witness
    points are minimisers, so their own motion along the surfaces does not change ``d`` to
    first order. Each such pair adds the row::

        nᵀ (J_b(p_b) − J_a(p_a)) v  >=  −(bound_scaling / dt) · max(d − d_s, 0)

    CartesI/O's form (OpenSoT's ``CollisionAvoidance``, with the velocity ``v = Δq/dt``): a
    pair closes at most the fraction ``bound_scaling`` of its margin ``d − d_s`` per period,
    so it approaches ``d_s`` geometrically and never crosses it (to first order); a pair
    already inside ``d_s`` may not come closer. ``v = 0`` satisfies every row, so the rows
    never make a solve infeasible by themselves. Beyond ``max_pairs`` pairs within ``d_i``
    the farthest are dropped (the rows are in no particular order).
    """

    kind = TaskKind.COLLISION_CONSTRAINT

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        super().__init__(spec, robot)
        self._setup(spec, robot)
        self.max_rows = self.max_pairs
        self._tick = -1

    def fill(self, G: np.ndarray, h_l: np.ndarray, h_u: np.ndarray, dt: float, tick: int) -> int:
        active = self.query.update()
        k = active.count
        self.query.jacobian_rows(G)
        h_l[:k] = damper_lower_bounds(active.distance[:k], self.safety, self.bound_scaling / dt)
        h_u[:k] = math.inf
        self.blocking = int(np.count_nonzero(active.distance[:k] <= self.safety + BLOCKING))
        self._tick = tick
        return k


class CollisionTask(CollisionAvoidance, Task):
    """Soft repulsion of every pair closer than the influence distance (in a level).

    Row ``k`` (one per near pair, unused rows zero) is ``ḋ_k = nᵀ(J_b(p_b) − J_a(p_a)) v``
    (see :class:`CollisionConstraint`) with error ``e_k = d_i − d_k``, so the solver is asked
    for ``ḋ_k = (lambda/dt)(d_i − d_k)``: each near pair is pushed back towards the influence
    distance (OpenSoT's ``CollisionRepulsiveField``). Soft: a level above may override it; use
    the constraint for a guarantee. ``max_pairs`` rows.
    """

    kind = TaskKind.COLLISION_TASK

    def __init__(self, spec: TaskSpec, robot: RobotModel) -> None:
        self.full_size = int(spec.params["max_pairs"])
        super().__init__(spec, robot)
        self._setup(spec, robot)

    def compute(self) -> None:
        active = self.query.update()
        k = active.count
        J, e = self.J, self.e
        self.query.jacobian_rows(J)
        J[k:] = 0.0
        e[:k] = repulsion_errors(active.distance[:k], self.influence)
        e[k:] = 0.0


def _keys(task: bool) -> dict[str, Key]:
    keys = {
        "bound_scaling": Key(
            lambda v, k: rules.number(v, k, 0.0, 1.0, low_open=True),
            0.1,
            "fraction of a pair's margin d − d_s it may close in one period (constraint)",
        ),
        "distance_threshold": Key(
            _distance(MIN_DISTANCE, MAX_DISTANCE, "the safety distance d_s"),
            0.001,
            "safety distance d_s (m)",
        ),
        "influence_distance": Key(
            _optional_distance, None, "pairs farther than d_i cost nothing (m; d_s + 0.05)"
        ),
        "detection_threshold": Key(
            _optional_distance, None, "CartesI/O's name of influence_distance"
        ),
        "max_pairs": Key(_max_pairs, 50, "most pairs (rows) at once, the closest kept"),
        "pairs": Key(_pairs, None, "exactly these [link, link] pairs (instead of the default)"),
        "whitelist": Key(_entries, None, "keep only default pairs with these links or pairs"),
        "blacklist": Key(_entries, [], "drop pairs with these links, or these pairs"),
        "env_collision_links": Key(_links, None, "links checked against the environment"),
        "obstacles": Key(_names, None, "scene objects and environment shapes to avoid"),
        "environment": Key(_environment, [], "extra shapes: box, sphere, capsule, ..."),
        "collision_urdf_path": Key(_path, None, "URDF whose geometry the capsules fit"),
        "collision_srdf_path": Key(_path, None, "SRDF with more disable_collisions pairs"),
    }
    if task:
        keys["bound_scaling"] = Key(
            keys["bound_scaling"].rule, 0.1, "accepted (CartesI/O), unused by the task"
        )
    return keys


CONSTRAINT_TYPE: TaskType = builtin_type(
    CollisionConstraint,
    Reference.NONE,
    summary="self- and environment collision avoidance: velocity-damper inequality rows",
    keys=_keys(task=False),
    check=_check,
)
TASK_TYPE: TaskType = builtin_type(
    CollisionTask,
    Reference.NONE,
    summary="soft repulsion of near link pairs (a task in a level)",
    keys=_keys(task=True),
    check=_check,
)
