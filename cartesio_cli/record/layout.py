"""Row layout: one recorded tick as a flat row of float64, cheap to fill on the control side.

The control side never serializes messages: :class:`RowEncoder` copies a
:class:`~cartesio_cli.runtime.snapshot.Snapshot` (and, on MuJoCo, the simulation's ground
truth) into a preallocated row with a few NumPy assignments. Strings (base links, modes,
solver status, contact bodies) travel as codes of a :class:`StringTable`; new strings go to
the writer as events before the first row that uses them. The :class:`Layout` (plain data,
JSON-friendly) tells the writer process where each field sits and how to name the topics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from cartesio_cli.interface.force_handle import ForceReferenceMixin
from cartesio_cli.interface.handles import PosturalHandle, ReferenceHandle
from cartesio_cli.runtime.snapshot import Snapshot, TaskSnapshot

#: Contact pairs per row on MuJoCo (more are dropped from the row, and counted).
MAX_CONTACT_PAIRS = 24


@dataclass
class TaskLayout:
    """Where one task's fields sit in the row."""

    name: str
    kind: str
    distal_link: str
    rows: int
    has_pose: bool
    # active, gain, mode, state, base; weight[rows]; error[rows]; ref 7, pose 7, twist 6;
    # reference position of each posture joint; the force reference (6)
    offset: int
    posture: list[str] = field(default_factory=list)  # joints of a posture reference
    force: bool = False  # a force reference (Interaction, Force)

    @property
    def size(self) -> int:
        """Number of floats."""
        blocks = (20 if self.has_pose else 0) + len(self.posture) + (6 if self.force else 0)
        return 5 + 2 * self.rows + blocks

    @property
    def force_offset(self) -> int:
        """Where the force reference starts in the row (meaningful if :attr:`force`)."""
        return self.offset + 5 + 2 * self.rows + (20 if self.has_pose else 0) + len(self.posture)


@dataclass
class JointLayout:
    """How a named joint's position and velocity come out of q and v."""

    name: str
    q: int
    v: int
    continuous: bool  # (cos, sin) pair in q


@dataclass
class Layout:
    """A row's fields, and what the writer needs to name and fill its topics."""

    nq: int
    nv: int
    dt: float
    joints: list[JointLayout]
    tasks: list[TaskLayout]
    base_frame: str | None  # floating base link (its pose is q[0:7])
    objects: list[str] = field(default_factory=list)  # MuJoCo scene objects
    sim: bool = False  # measured state and contacts from MuJoCo
    width: int = 0
    version: int = 0
    frames: list[str] = field(default_factory=list)  # link poses in the row (7 each, world)

    # Fixed head: tick, time, compute, wall, controller code, solver-status code.
    HEAD = 6

    def __post_init__(self) -> None:
        if self.width == 0:
            self.width = self._compute_width()

    @property
    def q_offset(self) -> int:
        """Start of q (then v, then com)."""
        return self.HEAD

    @property
    def _tasks_end(self) -> int:
        return self.tasks[-1].offset + self.tasks[-1].size if self.tasks else self._tasks_offset

    @property
    def _tasks_offset(self) -> int:
        return self.HEAD + self.nq + self.nv + 3

    @property
    def frames_offset(self) -> int:
        """Start of the frames block: one pose (x, y, z, quaternion) per frame."""
        return self._tasks_end

    @property
    def sim_offset(self) -> int:
        """Start of the simulation block: q, v, objects (7 each), contacts."""
        return self.frames_offset + 7 * len(self.frames)

    @property
    def contacts_offset(self) -> int:
        """Start of the contacts: count, then per pair body1, body2 codes and force (3)."""
        return self.sim_offset + self.nq + self.nv + 7 * len(self.objects)

    def _compute_width(self) -> int:
        offset = self._tasks_offset
        for task in self.tasks:
            task.offset = offset
            offset += task.size
        width = self.sim_offset
        if self.sim:
            width = self.contacts_offset + 1 + 5 * MAX_CONTACT_PAIRS
        return width

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the writer process."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Layout:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        data["joints"] = [JointLayout(**j) for j in data["joints"]]
        data["tasks"] = [TaskLayout(**t) for t in data["tasks"]]
        return cls(**data)


class StringTable:
    """Codes for strings; ``on_new(code, text)`` is called the first time a string is seen
    (one table can serve several row streams: :meth:`listen`)."""

    def __init__(self, on_new: Callable[[int, str], None]) -> None:
        self.codes: dict[str, int] = {}
        self._listeners = [on_new]

    def code(self, text: str) -> int:
        """The code of ``text`` (assigned on first use)."""
        code = self.codes.get(text)
        if code is None:
            code = len(self.codes)
            self.codes[text] = code
            for on_new in self._listeners:
                on_new(code, text)
        return code

    def listen(self, on_new: Callable[[int, str], None]) -> None:
        """Call ``on_new`` for every code there is (at once) and every new one."""
        for text, code in list(self.codes.items()):
            on_new(code, text)
        self._listeners.append(on_new)


def same_up_to_sim(a: Layout, b: Layout) -> bool:
    """Whether rows of ``a`` and ``b`` agree up to the simulation block (head, state, tasks,
    frames): a row of one is then a prefix of the other's."""

    # width -1 is kept as given: a width of 0 would be recomputed, and the recomputation
    # writes the offsets into the TaskLayouts the copy shares with the original.
    def strip(layout: Layout) -> Layout:
        return replace(layout, sim=False, objects=[], version=0, width=-1)

    return strip(a) == strip(b)


def layout_for(loop: Any, snapshot: Snapshot, sim: Any | None = None, version: int = 0) -> Layout:
    """The layout matching a snapshot of ``loop`` (and a MuJoCo backend ``sim``)."""
    robot = loop.robot
    model = robot.model
    joints = []
    for name in snapshot.joint_names:
        if not model.existJointName(name):
            continue
        joint = model.joints[model.getJointId(name)]
        if joint.nv != 1:
            continue
        joints.append(JointLayout(name, int(joint.idx_q), int(joint.idx_v), joint.nq == 2))
    tasks = [
        TaskLayout(
            name=t.name,
            kind=t.kind,
            distal_link=t.distal_link,
            rows=int(t.error.size),
            has_pose=t.pose is not None and t.reference is not None,
            offset=0,
            posture=list(t.posture_reference or {}),
            force=t.force_reference is not None,
        )
        for t in snapshot.tasks.values()
    ]
    base = None
    if robot.floating_base:
        frame = next(f for f in model.frames if f.parentJoint == 1 and f.name != "root_joint")
        base = str(frame.name)
    objects = list(sim.object_poses()) if sim is not None else []
    return Layout(
        nq=int(robot.nq),
        nv=int(robot.nv),
        dt=float(loop.dt),
        joints=joints,
        tasks=tasks,
        base_frame=base,
        objects=objects,
        sim=sim is not None,
        version=version,
        frames=list(snapshot.frames),
    )


class RowEncoder:
    """Fills rows of a :class:`Layout` from snapshots (runs on the control side)."""

    def __init__(self, layout: Layout, strings: StringTable, sim: Any | None = None) -> None:
        self.layout = layout
        self.strings = strings
        self.sim = sim
        self.truncated_contacts = 0
        self._tasks = [
            (t.offset, t.rows, t.has_pose, len(t.posture), t.force) for t in layout.tasks
        ]
        self._names = [t.name for t in layout.tasks]
        self._postures = [t.posture for t in layout.tasks]
        self._bound: Any = None  # the controller encode_live's plan was made for
        self._plan: list[tuple[Any, Any, int, int, int, int, int]] = []
        self._frame_ids: list[int] = []

    def matches(self, snapshot: Snapshot) -> bool:
        """Whether the snapshot still has this layout's tasks and sizes."""
        lay = self.layout
        if snapshot.q.size != lay.nq or list(snapshot.tasks) != self._names:
            return False
        if list(snapshot.frames) != lay.frames:
            return False
        return all(
            t.error.size == rows
            and (t.pose is not None) == has_pose
            and list(t.posture_reference or {}) == posture
            and (t.force_reference is not None) == force
            for t, (_, rows, has_pose, _, force), posture in zip(
                snapshot.tasks.values(), self._tasks, self._postures, strict=True
            )
        )

    def encode(self, snapshot: Snapshot, wall: float, row: np.ndarray) -> None:
        """Write one snapshot into ``row`` (length ``layout.width``)."""
        code = self.strings.code
        to_xyzquat = pin.SE3ToXYZQUAT
        self._head(row, snapshot.tick, snapshot.time, snapshot.compute_time, wall)
        row[4] = code(snapshot.controller)
        row[5] = code(snapshot.solver_status)
        self._state(row, snapshot.q, snapshot.v, snapshot.com)
        for task, (o, rows, has_pose, joints, force) in zip(
            snapshot.tasks.values(), self._tasks, strict=True
        ):
            self._task_head(row, o, task.active, task.lambda_, task.weight, task.error)
            self._task_codes(row, o, task.control_mode, task.state, task.base_link)
            o += 5 + 2 * rows
            if has_pose:
                row[o : o + 7] = to_xyzquat(task.reference)
                row[o + 7 : o + 14] = to_xyzquat(task.pose)
                row[o + 14 : o + 20] = task.velocity_reference
                o += 20
            if joints:
                row[o : o + joints] = list(task.posture_reference.values())  # type: ignore[union-attr]
                o += joints
            if force:
                row[o : o + 6] = task.force_reference
        self._frames(row, snapshot.frames)
        if self.sim is not None:
            self.encode_sim(row)

    def encode_live(self, loop: Any, started: float, row: np.ndarray) -> None:
        """Write the state of ``loop`` now into ``row``: what :meth:`encode` writes for
        ``take_snapshot(loop, loop.last_compute_time, layout.frames, started)``, without
        building the snapshot (the control process's per-tick path: no task or pose objects,
        no copies). The layout must be the running controller's (:meth:`matches` after a
        controller swap)."""
        controller, robot = loop.controller, loop.robot
        if self._bound is not controller:
            self._bind(controller, robot)
        code = self.strings.code
        self._head(row, loop.ticks, loop.time, loop.last_compute_time, started)
        row[4] = code(controller.name)
        row[5] = code(controller.last_result.status)
        self._state(row, loop.q, loop.v, robot.com())
        for handle, task, o, rows, pose_at, joints, force_at in self._plan:
            self._task_head(row, o, task.active, task.lambda_, task.weights, task.e[task.rows])
            if pose_at:  # a ReferenceHandle
                mode, state = handle.get_control_mode().value, handle.get_task_state().value
                self._task_codes(row, o, mode, state, handle.get_base_link())
                handle.write_pose_row(row[pose_at : pose_at + 20])
            else:
                self._task_codes(row, o, "position", "online", "world")
            if joints:
                end = o + 5 + 2 * rows + (20 if pose_at else 0)
                handle.write_posture_row(row[end : end + joints])
            if force_at:
                handle.write_force_row(row[force_at : force_at + 6])
        o = self.layout.frames_offset
        for frame in self._frame_ids:
            row[o : o + 7] = pin.SE3ToXYZQUAT(robot.data.oMf[frame])
            o += 7
        if self.sim is not None:
            self.encode_sim(row)

    def _bind(self, controller: Any, robot: Any) -> None:
        """Resolve, once per controller, each task's handle and where its blocks sit."""
        self._plan = []
        tasks = zip(self._names, self._tasks, self.layout.tasks, strict=True)
        for name, (o, rows, has_pose, joints, force), task_layout in tasks:
            handle = controller.get_task(name)
            if has_pose and not isinstance(handle, ReferenceHandle):
                raise TypeError(f"task '{name}' has a pose block but no pose reference")
            if joints and not isinstance(handle, PosturalHandle):
                raise TypeError(f"task '{name}' has a posture block but no posture reference")
            if force and not isinstance(handle, ForceReferenceMixin):
                raise TypeError(f"task '{name}' has a force block but no force reference")
            pose_at = o + 5 + 2 * rows if has_pose else 0
            force_at = task_layout.force_offset if force else 0
            self._plan.append((handle, handle.task, o, rows, pose_at, joints, force_at))
        self._frame_ids = [robot.frame_id(name) for name in self.layout.frames]
        self._bound = controller

    # One place for each block of the row, shared by both encoders.
    @staticmethod
    def _head(row: np.ndarray, tick: int, time: float, compute: float, wall: float) -> None:
        row[0] = tick
        row[1] = time
        row[2] = compute
        row[3] = wall

    def _state(self, row: np.ndarray, q: np.ndarray, v: np.ndarray, com: np.ndarray) -> None:
        o, nq, nv = self.layout.q_offset, self.layout.nq, self.layout.nv
        row[o : o + nq] = q
        row[o + nq : o + nq + nv] = v
        row[o + nq + nv : o + nq + nv + 3] = com

    @staticmethod
    def _task_head(
        row: np.ndarray, o: int, active: bool, gain: float, weight: Any, error: Any
    ) -> None:
        rows = len(error)
        row[o] = active
        row[o + 1] = gain
        row[o + 5 : o + 5 + rows] = weight
        row[o + 5 + rows : o + 5 + 2 * rows] = error

    def _task_codes(self, row: np.ndarray, o: int, mode: str, state: str, base: str) -> None:
        code = self.strings.code
        row[o + 2] = code(mode)
        row[o + 3] = code(state)
        row[o + 4] = code(base)

    def _frames(self, row: np.ndarray, frames: dict[str, pin.SE3]) -> None:
        o = self.layout.frames_offset
        for name in self.layout.frames:
            row[o : o + 7] = pin.SE3ToXYZQUAT(frames[name])
            o += 7

    def encode_sim(self, row: np.ndarray) -> None:
        """Write the simulation block (measured state, objects, contacts) of ``row``."""
        lay, sim = self.layout, self.sim
        assert sim is not None
        o = lay.sim_offset
        row[o : o + lay.nq] = sim.measured_q()
        row[o + lay.nq : o + lay.nq + lay.nv] = sim.measured_v()
        o += lay.nq + lay.nv
        for name in lay.objects:
            row[o : o + 7] = pin.SE3ToXYZQUAT(sim.body_pose(name))
            o += 7
        contacts = sim.contact_forces()
        if len(contacts) > MAX_CONTACT_PAIRS:
            self.truncated_contacts += 1
        row[o] = min(len(contacts), MAX_CONTACT_PAIRS)
        o += 1
        row[o : o + 5 * MAX_CONTACT_PAIRS] = 0.0  # no stale pairs from an earlier tick
        for (body1, body2), force in list(contacts.items())[:MAX_CONTACT_PAIRS]:
            row[o] = self.strings.code(body1)
            row[o + 1] = self.strings.code(body2)
            row[o + 2 : o + 5] = force
            o += 5


class RowDecoder:
    """Snapshots back from rows: the inverse of :class:`RowEncoder`, run by the clients of a
    control process. ``strings`` maps codes to text and grows as string events arrive."""

    def __init__(self, layout: Layout, strings: dict[int, str], joint_names: list[str]) -> None:
        self.layout = layout
        self.strings = strings
        self.joint_names = joint_names

    def _text(self, code: float) -> str:
        return self.strings.get(int(code), "?")

    def solution(
        self, row: np.ndarray, layout: Layout | None = None
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """A row's tick and joint solution ``(tick, q, v)``, without decoding the rest (the
        arrays are views of ``row``)."""
        lay = layout or self.layout
        o, nq, nv = lay.q_offset, lay.nq, lay.nv
        return int(row[0]), row[o : o + nq], row[o + nq : o + nq + nv]

    @staticmethod
    def timing(row: np.ndarray) -> tuple[float, float]:
        """When a row's tick started (``perf_counter``) and its compute time, in seconds."""
        return float(row[3]), float(row[2])

    def decode(self, row: np.ndarray, layout: Layout | None = None) -> Snapshot:
        """The snapshot a row holds (arrays are copies: the row may be reused); ``layout``:
        the row's, if not the current one (a row read before a layout change)."""
        lay, text = layout or self.layout, self._text
        tasks: dict[str, TaskSnapshot] = {}
        for t in lay.tasks:
            p = t.offset
            rows = t.rows
            pose = reference = twist = None
            posture = None
            w = p + 5 + 2 * rows
            if t.has_pose:
                reference = pin.XYZQUATToSE3(row[w : w + 7])
                pose = pin.XYZQUATToSE3(row[w + 7 : w + 14])
                twist = row[w + 14 : w + 20].copy()
                w += 20
            if t.posture:
                posture = dict(zip(t.posture, row[w : w + len(t.posture)].tolist(), strict=True))
                w += len(t.posture)
            force = row[w : w + 6].copy() if t.force else None
            tasks[t.name] = TaskSnapshot(
                name=t.name,
                kind=t.kind,
                active=bool(row[p]),
                lambda_=float(row[p + 1]),
                weight=row[p + 5 : p + 5 + rows].copy(),
                error=row[p + 5 + rows : p + 5 + 2 * rows].copy(),
                base_link=text(row[p + 4]),
                distal_link=t.distal_link,
                control_mode=text(row[p + 2]),
                state=text(row[p + 3]),
                pose=pose,
                reference=reference,
                velocity_reference=twist,
                posture_reference=posture,
                force_reference=force,
            )
        tick, q, v = self.solution(row, lay)
        started, compute = self.timing(row)
        com = lay.q_offset + lay.nq + lay.nv
        return Snapshot(
            tick=tick,
            time=float(row[1]),
            controller=text(row[4]),
            q=q.copy(),
            v=v.copy(),
            joint_names=self.joint_names,
            com=row[com : com + 3].copy(),
            tasks=tasks,
            solver_status=text(row[5]),
            compute_time=compute,
            frames={
                name: pin.XYZQUATToSE3(row[f : f + 7])
                for name, f in zip(
                    lay.frames, range(lay.frames_offset, lay.sim_offset, 7), strict=True
                )
            },
            started=started,
        )
