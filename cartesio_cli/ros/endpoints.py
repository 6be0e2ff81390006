"""The auto-generated per-task and global ROS 2 API (inputs: topics and services).

For every task of the stack, by the reference its type's registry record names (names after
CartesI/O's, under ``/cartesian``):

* all: services ``<task>/set_active`` (std_srvs/SetBool), ``<task>/get_task_properties``;
* pose (Cartesian) / gaze: ``<task>/reference`` (PoseStamped, in the base link),
  ``<task>/velocity_reference`` (TwistStamped, in the header's frame), services
  ``<task>/set_control_mode`` and (Cartesian) ``<task>/set_base_link``;
* point (Com, any point type): ``<task>/reference`` (PointStamped, world),
  ``<task>/set_control_mode``;
* posture (Postural): ``<task>/reference`` (JointState, by joint name);
* a force reference (Interaction, Force): ``<task>/force_reference`` (WrenchStamped, world
  axes: the header's frame empty or ``world``).

Global services: ``get_task_list``, ``load_controller``, ``reset`` (std_srvs/Trigger) and
``command`` (any runtime :class:`Command` as JSON — what :class:`RosClient` uses).

Callbacks run in executor threads and only build commands: topics (on their own node and
events executor) go through a :class:`LatestWins` stream, services wait for the loop's answer
(one tick).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from cartesio_msgs.srv import (
    Command as CommandSrv,
)
from cartesio_msgs.srv import (
    GetTaskList,
    GetTaskProperties,
    LoadController,
    SetBaseLink,
    SetControlMode,
)
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped, WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError
from cartesio_cli.ros import guard, names
from cartesio_cli.ros.bridge import CallResult, LoopBridge
from cartesio_cli.ros.conversions import (
    pose_args,
    posture_args,
    properties_msg,
    twist_list,
    wrench_list,
)
from cartesio_cli.ros.streams import LatestWins, merge_posture
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.snapshot import TaskSnapshot
from cartesio_cli.stack.registry import Reference, takes_force_reference

QUEUE_DEPTH = 10


def _respond(response: Any, result: CallResult) -> Any:
    response.success = result.success
    response.message = rules.safe_text(result.message)
    return response


class TaskEndpoints:
    """The subscriptions and services of one task."""

    def __init__(
        self, node: Any, bridge: LoopBridge, task: TaskSnapshot, stream_node: Any = None
    ) -> None:
        self.node = node
        self.stream_node = stream_node or node  # subscriptions (a fast executor)
        self.bridge = bridge
        self.name = task.name
        self.kind = task.kind
        reference = task.reference_kind
        self.streams: dict[str, LatestWins] = {}
        self.handles: list[Any] = []
        topic = lambda leaf: names.task_topic(self.name, leaf)  # noqa: E731
        self._service(SetBool, topic(names.SET_ACTIVE), self._set_active)
        self._service(GetTaskProperties, topic(names.GET_TASK_PROPERTIES), self._properties)
        if reference.takes_pose:
            self._subscribe(PoseStamped, topic(names.REFERENCE), self._on_pose, raw=True)
            self._subscribe(TwistStamped, topic(names.VELOCITY_REFERENCE), self._on_twist, raw=True)
        elif reference is Reference.POINT:
            self._subscribe(PointStamped, topic(names.REFERENCE), self._on_point, raw=True)
        elif reference is Reference.POSTURE:
            self._subscribe(JointState, topic(names.REFERENCE), self._on_posture)
            self.streams["set_reference_posture"] = LatestWins(bridge, merge_posture)
        if reference.moves_in_space:
            self._service(SetControlMode, topic(names.SET_CONTROL_MODE), self._set_mode)
        if reference is Reference.POSE:
            self._service(SetBaseLink, topic(names.SET_BASE_LINK), self._set_base_link)
        if takes_force_reference(task.kind):
            force = topic(names.FORCE_REFERENCE)
            self._subscribe(WrenchStamped, force, self._on_wrench, raw=True)

    # ------------------------------------------------------------------ plumbing
    def _service(self, srv_type: Any, name: str, callback: Any) -> None:
        guarded = guard.service(callback, self.bridge.report)
        self.handles.append(self.node.create_service(srv_type, name, guarded))

    def _subscribe(self, msg_type: Any, name: str, callback: Any, raw: bool = False) -> None:
        guarded = guard.subscription(callback, self.bridge.report)
        sub = self.stream_node.create_subscription(msg_type, name, guarded, QUEUE_DEPTH, raw=raw)
        self.handles.append(sub)

    def _stream(self, method: str, args: Callable[[], dict[str, Any]]) -> None:
        """Offer a reference to its stream; ``args`` is evaluated only if it is sent."""
        stream = self.streams.get(method)
        if stream is None:
            stream = self.streams[method] = LatestWins(self.bridge)
        stream.offer(lambda: self.bridge.command(method, self.name, **args()))

    def _call(self, method: str, **args: Any) -> CallResult:
        return self.bridge.call(self.bridge.command(method, self.name, **args))

    def _check_frame(self, frame_id: str) -> None:
        """A reference's header frame must be empty or the task's base link."""
        if not frame_id:
            return
        rules.name(frame_id, "the header's frame_id", task=self.name)
        base = self.bridge.task(self.name).base_link
        if frame_id not in (base, names.tf_frame(base)):
            raise CartesioError(
                f"the reference is in frame '{frame_id}' but the task is expressed in '{base}' "
                "(leave frame_id empty or set the base link first)",
                task=self.name,
            )

    # ------------------------------------------------------------------ topics
    # Pose, twist and point arrive serialised; decoding happens only for the one sent.
    def _on_pose(self, data: bytes) -> None:
        def args() -> dict[str, Any]:
            msg = deserialize_message(data, PoseStamped)
            self._check_frame(msg.header.frame_id)
            return {"pose": pose_args(msg.pose)}

        self._stream("set_pose_reference", args)

    def _on_twist(self, data: bytes) -> None:
        def args() -> dict[str, Any]:
            msg = deserialize_message(data, TwistStamped)
            frame = msg.header.frame_id
            if frame.startswith(names.TF_PREFIX):
                frame = frame[len(names.TF_PREFIX) :]
            if frame:
                rules.name(frame, "the header's frame_id", task=self.name)
            return {"twist": twist_list(msg.twist), "frame": frame or None}

        self._stream("set_velocity_reference", args)

    def _on_point(self, data: bytes) -> None:
        def args() -> dict[str, Any]:
            msg = deserialize_message(data, PointStamped)
            self._check_frame(msg.header.frame_id)
            p = msg.point
            return {"position": [p.x, p.y, p.z]}

        self._stream("set_position_reference", args)

    def _on_wrench(self, data: bytes) -> None:
        def args() -> dict[str, Any]:
            msg = deserialize_message(data, WrenchStamped)
            frame = msg.header.frame_id
            if frame and frame not in ("world", names.tf_frame("world")):
                rules.name(frame, "the header's frame_id", task=self.name)
                raise CartesioError(
                    f"a force reference is in world axes, not '{frame}' (leave frame_id empty)",
                    task=self.name,
                )
            return {"wrench": wrench_list(msg.wrench)}

        self._stream("set_force_reference", args)

    def _on_posture(self, msg: JointState) -> None:
        try:
            posture = posture_args(msg, self.name)  # checked now: partial postures merge
        except CartesioError as exc:
            self.bridge.report(exc.format())
            return
        self.streams["set_reference_posture"].offer(
            self.bridge.command("set_reference_posture", self.name, posture=posture)
        )

    # ------------------------------------------------------------------ services
    def _set_active(self, request: Any, response: Any) -> Any:
        return _respond(response, self._call("set_active", active=bool(request.data)))

    def _set_mode(self, request: Any, response: Any) -> Any:
        return _respond(response, self._call("set_control_mode", mode=request.ctrl_mode))

    def _set_base_link(self, request: Any, response: Any) -> Any:
        return _respond(response, self._call("set_base_link", base_link=request.base_link))

    def _properties(self, _request: Any, response: Any) -> Any:
        task = self.bridge.latest.tasks.get(self.name)
        if task is None:
            return _respond(response, self.bridge.reject(f"unknown task '{self.name}'"))
        response.properties = properties_msg(task)
        response.success = True
        return response


class GlobalEndpoints:
    """The controller-wide services."""

    def __init__(self, node: Any, bridge: LoopBridge) -> None:
        self.node = node
        self.bridge = bridge
        services = [
            (GetTaskList, names.GET_TASK_LIST, self._task_list),
            (LoadController, names.LOAD_CONTROLLER, self._load_controller),
            (Trigger, names.RESET, self._reset),
            (CommandSrv, names.COMMAND, self._command),
        ]
        self.handles = [
            node.create_service(kind, name, guard.service(callback, bridge.report))
            for kind, name, callback in services
        ]

    def _task_list(self, _request: Any, response: Any) -> Any:
        tasks = self.bridge.latest.tasks
        response.names = list(tasks)
        response.types = [t.kind for t in tasks.values()]
        return response

    def _load_controller(self, request: Any, response: Any) -> Any:
        command = self.bridge.command("load_controller", name=request.controller_name)
        return _respond(response, self.bridge.call(command))

    def _reset(self, _request: Any, response: Any) -> Any:
        return _respond(response, self.bridge.call(self.bridge.command("reset")))

    def _command(self, request: Any, response: Any) -> Any:
        try:
            command = command_from_json(request.json, self.bridge.source)
        except CartesioError as exc:
            result = self.bridge.reject(exc.format())
        else:
            result = self.bridge.call(command)
        _respond(response, result)
        try:
            response.result_json = json.dumps(result.value, allow_nan=False)
        except (TypeError, ValueError):
            response.result_json = json.dumps(str(result.value))
        response.tick = result.tick
        return response


def command_from_json(text: str, source: str) -> Command:
    """A :class:`Command` from the JSON text of ``/cartesian/command``, or a clear error."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > rules.MAX_JSON_BYTES:
        raise CartesioError(
            f"malformed command JSON: {size} bytes (at most {rules.MAX_JSON_BYTES})"
        )
    try:
        data = json.loads(text)
    except RecursionError:
        raise CartesioError("malformed command JSON: nested too deeply") from None
    except ValueError as exc:
        raise CartesioError(f"malformed command JSON: {rules.quote(str(exc))}") from None
    if rules.json_depth(data) > rules.MAX_JSON_DEPTH:
        raise CartesioError(
            f"malformed command JSON: nested deeper than {rules.MAX_JSON_DEPTH} levels"
        )
    if not isinstance(data, dict) or not isinstance(data.get("method"), str):
        raise CartesioError("malformed command JSON: expected an object with a 'method'")
    unknown = set(data) - {"method", "task", "args", "source"}
    if unknown:
        raise CartesioError(f"malformed command JSON: unknown keys {rules.quote(sorted(unknown))}")
    args = data.get("args", {})
    if not isinstance(args, dict):
        raise CartesioError("malformed command JSON: 'args' must be an object")
    task = data.get("task")
    if task is not None and not isinstance(task, str):
        raise CartesioError("malformed command JSON: 'task' must be a string or null")
    command = Command(data["method"], task, args, source)
    command.validate()
    return command
