"""Topics of a recording and how a batch of rows becomes their messages (writer side).

Per tick (every recorded row):

* ``/joint_states`` — ``sensor_msgs/JointState``: actuated joints, position and velocity;
* ``/cartesio/state`` — ``cartesio_msgs/RobotState``: floating base pose and twist, CoM;
* ``/cartesio/timing`` — ``cartesio_msgs/LoopTiming``: period and compute time;
* ``/cartesian/<task>/state`` — ``cartesio_msgs/TaskState``: reference, pose, error, mode...;
* on MuJoCo: ``/sim/joint_states``, ``/sim/objects`` (``tf2_msgs/TFMessage``, world ->
  object), ``/sim/contacts`` (``cartesio_msgs/ContactForces``).

Every ``tf_every`` rows (standard types for viewers, 100 Hz by default): ``/tf`` (the moving
edges of the robot's link tree, ``ci/<parent link>`` -> ``ci/<link>``, computed here from q as
robot_state_publisher would) and, per pose-like task, ``/cartesian/<task>/current_reference``
(``geometry_msgs/PoseStamped``). Once, at t = 0: ``/tf_static`` (the fixed edges) and
``/robot_description`` (the URDF, as a viewer needs it). Events: ``/cartesio/commands``,
``/cartesio/behavior/transitions``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from cartesio_cli.record import msgs
from cartesio_cli.record.cdr import CdrTemplate, fill, stamps
from cartesio_cli.record.layout import Layout
from cartesio_cli.robot.tf_tree import LinkTree

COMMANDS = "/cartesio/commands"
TRANSITIONS = "/cartesio/behavior/transitions"
METADATA = "/cartesio/metadata"
JOINT_STATES = "/joint_states"
STATE = "/cartesio/state"
TIMING = "/cartesio/timing"
TF = "/tf"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "/robot_description"
SIM_JOINT_STATES = "/sim/joint_states"
SIM_OBJECTS = "/sim/objects"
SIM_CONTACTS = "/sim/contacts"


def task_topic(task: str, leaf: str) -> str:
    """``/cartesian/<task>/<leaf>``."""
    return f"/cartesian/{task}/{leaf}"


Sources = dict[str, np.ndarray]


@dataclass
class TopicPlan:
    """One topic: its type, which rows it takes, and how to lay out a message.

    ``variant`` picks the row columns holding string codes that change the message's layout
    (a base link, a control mode); ``build(strings)`` makes the template for one combination.
    """

    topic: str
    msgtype: str
    sources: Callable[[np.ndarray], Sources]
    build: Callable[[tuple[str, ...]], CdrTemplate]
    variant: list[int] = field(default_factory=list)
    every: int = 1
    count_column: int | None = None  # variable-length variants (contacts): count column
    _templates: dict[tuple[int, ...], CdrTemplate] = field(default_factory=dict)

    def serialize(
        self, rows: np.ndarray, strings: dict[int, str]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Messages for the rows this topic takes, as ``(row indices, (n, size) uint8)`` groups.

        Each group shares one template (one combination of strings, hence one size).
        """
        k = rows.shape[0]
        if self.every > 1:
            take = np.flatnonzero(np.round(rows[:, 0]).astype(np.int64) % self.every == 0)
        else:
            take = np.arange(k)
        if take.size == 0:
            return []
        chosen = rows[take]
        out = []
        for key, members in self._groups(chosen):
            template = self._templates.get(key)
            if template is None:
                template = self.build(tuple(strings.get(c, "") for c in key))
                self._templates[key] = template
            part = chosen[members]
            out.append((take[members], fill(template, self.sources(part), part.shape[0])))
        return out

    def _groups(self, rows: np.ndarray) -> list[tuple[tuple[int, ...], np.ndarray]]:
        columns = list(self.variant)
        if self.count_column is not None:
            return [self._contact_key(rows[i], i) for i in range(rows.shape[0])]
        if not columns:
            return [((), np.arange(rows.shape[0]))]
        codes = np.round(rows[:, columns]).astype(np.int64)
        if (codes == codes[0]).all():
            return [(tuple(int(c) for c in codes[0]), np.arange(rows.shape[0]))]
        keys, inverse = np.unique(codes, axis=0, return_inverse=True)
        return [
            (tuple(int(c) for c in key), np.flatnonzero(inverse.ravel() == i))
            for i, key in enumerate(keys)
        ]

    def _contact_key(self, row: np.ndarray, index: int) -> tuple[tuple[int, ...], np.ndarray]:
        assert self.count_column is not None
        n = int(round(row[self.count_column]))
        start = self.count_column + 1
        codes = [int(round(row[start + 5 * i + j])) for i in range(n) for j in (0, 1)]
        return (tuple(codes), np.array([index]))


def _time_sources(rows: np.ndarray) -> Sources:
    return stamps(rows[:, 1])


def plans_for(layout: Layout, tf_every: int = 10, tree: LinkTree | None = None) -> list[TopicPlan]:
    """Every per-tick topic of a layout (``/tf`` from the link ``tree``, if given)."""
    plans = [_joint_states(layout, JOINT_STATES, layout.q_offset)]
    plans += [_robot_state(layout), _timing(layout)]
    for task in layout.tasks:
        plans += _task_plans(layout, task.name, tf_every)
    if tree is not None and tree.moving:
        plans.append(_tf(layout, tree, tf_every))
    if layout.sim:
        plans.append(_joint_states(layout, SIM_JOINT_STATES, layout.sim_offset))
        if layout.objects:
            plans.append(_objects(layout))
        plans.append(_contacts(layout))
    return plans


def _joint_states(layout: Layout, topic: str, q_offset: int) -> TopicPlan:
    names = [j.name for j in layout.joints]
    q_cols = np.array([q_offset + j.q for j in layout.joints], dtype=int)
    v_cols = np.array([q_offset + layout.nq + j.v for j in layout.joints], dtype=int)
    cont = np.array([i for i, j in enumerate(layout.joints) if j.continuous], dtype=int)

    def sources(rows: np.ndarray) -> Sources:
        position = rows[:, q_cols]
        if cont.size:
            c = q_cols[cont]
            position[:, cont] = np.arctan2(rows[:, c + 1], rows[:, c])
        return {**_time_sources(rows), "position": position, "velocity": rows[:, v_cols]}

    def build(_: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        t.header("")
        t.strings(names)
        t.f64_seq("position", len(names))
        t.f64_seq("velocity", len(names))
        t.f64_seq(None, 0)
        return t

    return TopicPlan(topic, msgs.JOINT_STATE, sources, build)


def _robot_state(layout: Layout) -> TopicPlan:
    o, nq, nv = layout.q_offset, layout.nq, layout.nv
    floating = layout.base_frame is not None

    def sources(rows: np.ndarray) -> Sources:
        k = rows.shape[0]
        if floating:
            base = rows[:, o : o + 7]
            twist = rows[:, o + nq : o + nq + 6]
        else:
            base = np.tile([0.0, 0, 0, 0, 0, 0, 1], (k, 1))
            twist = np.zeros((k, 6))
        return {
            **_time_sources(rows),
            "tick": rows[:, 0],
            "base.position": base[:, :3],
            "base.orientation": base[:, 3:],
            "twist": twist,
            "com": rows[:, o + nq + nv : o + nq + nv + 3],
        }

    def build(strings: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        t.header("world")
        t.u64("tick")
        t.string(strings[0])
        t.string(strings[1])
        t.boolean(value=floating)
        t.pose("base")
        t.twist("twist")
        t.f64_array("com", 3)
        return t

    return TopicPlan(STATE, msgs.ROBOT_STATE, sources, build, variant=[4, 5])


def _timing(layout: Layout) -> TopicPlan:
    state = {"wall": np.nan, "tick": 0.0}

    def sources(rows: np.ndarray) -> Sources:
        wall = rows[:, 3]
        tick = rows[:, 0]
        previous_wall = np.r_[state["wall"], wall[:-1]]
        previous_tick = np.r_[state["tick"], tick[:-1]]
        ticks = np.maximum(tick - previous_tick, 1.0)
        period = np.nan_to_num((wall - previous_wall) / ticks, nan=0.0)
        state["wall"], state["tick"] = float(wall[-1]), float(tick[-1])
        return {
            **_time_sources(rows),
            "tick": tick,
            "period": period,
            "compute": rows[:, 2],
            "nominal": np.full(rows.shape[0], layout.dt),
        }

    def build(_: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        t.header("")
        t.u64("tick")
        t.f64("period")
        t.f64("compute")
        t.f64("nominal")
        return t

    return TopicPlan(TIMING, msgs.LOOP_TIMING, sources, build)


def _task_plans(layout: Layout, name: str, pose_every: int) -> list[TopicPlan]:
    task = next(t for t in layout.tasks if t.name == name)
    o, rows_n, has_pose = task.offset, task.rows, task.has_pose
    w0, e0, p0 = o + 5, o + 5 + rows_n, o + 5 + 2 * rows_n
    f0 = task.force_offset

    def sources(rows: np.ndarray) -> Sources:
        src = {
            **_time_sources(rows),
            "active": rows[:, o] != 0,
            "task_lambda": rows[:, o + 1],
            "weight": rows[:, w0 : w0 + rows_n],
            "error": rows[:, e0 : e0 + rows_n],
        }
        if has_pose:
            src.update(
                {
                    "reference.position": rows[:, p0 : p0 + 3],
                    "reference.orientation": rows[:, p0 + 3 : p0 + 7],
                    "pose.position": rows[:, p0 + 7 : p0 + 10],
                    "pose.orientation": rows[:, p0 + 10 : p0 + 14],
                    "twist": rows[:, p0 + 14 : p0 + 20],
                }
            )
        if task.force:
            src["force_reference"] = rows[:, f0 : f0 + 6]
        return src

    def build_state(strings: tuple[str, ...]) -> CdrTemplate:
        mode, state, base = strings
        t = CdrTemplate()  # in the field order of interfaces/cartesio_msgs/msg/TaskState.msg
        t.header(base)
        t.string(task.name)
        t.string(task.kind)
        t.string(base)
        t.string(task.distal_link)
        t.boolean("active")
        t.string(mode)
        t.string(state)
        t.f64("task_lambda")
        t.f64_seq("weight", rows_n)
        t.f64_seq("error", rows_n)
        t.boolean(value=has_pose)
        if has_pose:
            t.pose("reference")
            t.pose("pose")
            t.twist("twist")
        else:
            for _ in range(2):
                t.f64_array(None, 6, 0.0)
                t.f64(value=1.0)  # identity quaternion w
            t.f64_array(None, 6)
        t.strings([])  # posture_names, posture_reference: live topic only
        t.f64_seq(None, 0)
        if task.force:
            t.f64_seq("force_reference", 6)
        else:
            t.f64_seq(None, 0)
        return t

    variant = [o + 2, o + 3, o + 4]
    plans = [TopicPlan(task_topic(name, "state"), msgs.TASK_STATE, sources, build_state, variant)]
    if has_pose:

        def build_pose(strings: tuple[str, ...]) -> CdrTemplate:
            t = CdrTemplate()
            t.header(strings[0])
            t.pose("reference")
            return t

        plans.append(
            TopicPlan(
                task_topic(name, "current_reference"),
                msgs.POSE_STAMPED,
                sources,
                build_pose,
                [o + 4],
                every=pose_every,
            )
        )
    return plans


def _transforms(t: CdrTemplate, pairs: list[tuple[str, str]]) -> None:
    t.u32(value=len(pairs))
    for i, (parent, child) in enumerate(pairs):
        t.header(parent)
        t.string(child)
        t.transform(f"tf{i}")


def _tf(layout: Layout, tree: LinkTree, every: int) -> TopicPlan:
    """The moving edges of the link tree, from each row's configuration."""
    o, nq = layout.q_offset, layout.nq
    pairs = tree.frames(tree.moving)

    def sources(rows: np.ndarray) -> Sources:
        poses = np.stack([tree.poses(row[o : o + nq], tree.moving) for row in rows])
        src = _time_sources(rows)
        for i in range(len(pairs)):
            src[f"tf{i}.position"] = poses[:, i, :3]
            src[f"tf{i}.orientation"] = poses[:, i, 3:]
        return src

    def build(_: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        _transforms(t, pairs)
        return t

    return TopicPlan(TF, msgs.TF_MESSAGE, sources, build, every=every)


def static_tf_message(tree: LinkTree, stamp: float = 0.0) -> bytes:
    """``/tf_static``: the fixed edges of the link tree (one message, latched in viewers)."""
    pairs = tree.frames(tree.static)
    poses = tree.poses(pin.neutral(tree.model), tree.static)  # fixed: any q will do
    t = CdrTemplate()
    _transforms(t, pairs)
    src = stamps(np.array([stamp]))
    for i in range(len(pairs)):
        src[f"tf{i}.position"] = poses[None, i, :3]
        src[f"tf{i}.orientation"] = poses[None, i, 3:]
    return bytes(fill(t, src, 1)[0])


def _objects(layout: Layout) -> TopicPlan:
    start = layout.sim_offset + layout.nq + layout.nv
    pairs = [("world", name) for name in layout.objects]

    def sources(rows: np.ndarray) -> Sources:
        src = _time_sources(rows)
        for i in range(len(pairs)):
            c = start + 7 * i
            src[f"tf{i}.position"] = rows[:, c : c + 3]
            src[f"tf{i}.orientation"] = rows[:, c + 3 : c + 7]
        return src

    def build(_: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        _transforms(t, pairs)
        return t

    return TopicPlan(SIM_OBJECTS, msgs.TF_MESSAGE, sources, build)


def _contacts(layout: Layout) -> TopicPlan:
    start = layout.contacts_offset

    def sources(rows: np.ndarray) -> Sources:
        src = _time_sources(rows)
        n = int(round(rows[0, start]))
        for i in range(n):
            src[f"force{i}"] = rows[:, start + 1 + 5 * i + 2 : start + 1 + 5 * i + 5]
        return src

    def build(strings: tuple[str, ...]) -> CdrTemplate:
        t = CdrTemplate()
        t.header("world")
        t.strings(strings[0::2])
        t.strings(strings[1::2])
        n = len(strings) // 2
        t.u32(value=n)
        for i in range(n):
            t.f64_array(f"force{i}", 3)
        return t

    return TopicPlan(SIM_CONTACTS, msgs.CONTACT_FORCES, sources, build, count_column=start)
