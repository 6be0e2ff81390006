"""A hostile client against a real server: no input stops the loop or a server thread.

The server (a subprocess, 1 kHz, Panda with a CoM task) is sent first every input that once
killed or stalled it, then a property-based campaign (hypothesis) of generated messages,
service requests, commands, parameters and reach goals for every endpoint. Throughout, a
monitor checks what matters: the server lives, the loop keeps ticking at its rate, no NaN
ever reaches ``/cartesian/solution``, no limit is violated, every refusal names what was
wrong (no ``internal error``, no traceback), and afterwards a valid reference still moves
the task. ``CARTESIO_CAMPAIGN=20000`` runs a longer campaign.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, robot
from ros_harness import (  # first: it skips this module where ROS 2 is missing
    PANDA_STACK,
    Topic,
    call_service,
    connected,
    home,
    matched,
    pose_stamped,
    server_process,
    use_ros_env,
    wait_for,
)

# isort: split
from cartesio_msgs.action import Reach
from cartesio_msgs.msg import Heartbeat, State
from cartesio_msgs.srv import Command as CommandSrv
from cartesio_msgs.srv import LoadController, SetBaseLink, SetControlMode
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import Parameter, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from cartesio_cli.ros import RosClient
from cartesio_cli.ros.transport import wait_future
from cartesio_cli.runtime.commands import GLOBAL_METHODS, TASK_METHODS

DOMAIN_ID = 101 + os.getpid() % 100
CAMPAIGN = int(os.environ.get("CARTESIO_CAMPAIGN", "2000"))
RATE = 1000.0
HEARTBEAT_RATE = 2.0
MAX_STALL = 0.25  # s: no period this long, whatever the input
RT = ("--rt-priority", "80")  # the control process asks for SCHED_FIFO (falls back if refused)
RECOVERED = 0.9  # fraction of the rate before the attack a 2 s window must reach after
# Under a barrage of ~100 requests a second (and controller swaps, ~25 ms each) the loop,
# sharing one process and GIL with the ROS executors, slows but never stops; it is back to
# its rate as soon as the barrage ends. Keeping 1 kHz through it is the real-time core's job.
MIN_RATE_UNDER_ATTACK = 0.3
STACK = {
    **PANDA_STACK,
    "stack": [["Hand"], ["Com", "Postural"]],
    "Com": {"type": "Com", "lambda": 0.05, "weight": 0.01},
}
NO_COM = {**PANDA_STACK}  # the same robot without the Com task (for a swap that removes it)
LEAKS = ("internal error", "Traceback", "Error: ", "Exception")


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def allowed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The server's --stack-dir: stacks a remote client may load, and hostile files."""
    folder = tmp_path_factory.mktemp("allowed")
    (folder / "no_com.yaml").write_text(yaml.safe_dump(NO_COM))
    (folder / "with_com.yaml").write_text(yaml.safe_dump(STACK))
    big = yaml.safe_dump(STACK) + "".join(
        f"Unused{i}: {{type: Postural, lambda: 0.01}}\n" for i in range(120_000)
    )
    (folder / "huge.yaml").write_text(big)  # ~5 MB
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    (folder / "bomb.yaml").write_text(bomb + yaml.safe_dump(STACK))
    (folder / "a_folder.yaml").mkdir()
    return folder


@pytest.fixture(scope="module")
def server(
    tmp_path_factory: pytest.TempPathFactory, allowed: Path
) -> Iterator[subprocess.Popen[str]]:
    folder = tmp_path_factory.mktemp("hostile")
    use_ros_env(folder, DOMAIN_ID)
    with server_process(folder, DOMAIN_ID, STACK, "--stack-dir", str(allowed), *RT) as (proc, _):
        yield proc


@pytest.fixture(scope="module")
def client(server: subprocess.Popen[str]) -> Iterator[RosClient]:
    with connected(DOMAIN_ID) as c:
        yield c


class Monitor:
    """What the server publishes while it is attacked: solutions, heartbeats, errors."""

    def __init__(self, client: RosClient) -> None:
        self.client = client
        self.bad_solutions = 0
        self.solutions = 0
        self._lock = threading.Lock()
        self.beats: list[Heartbeat] = []
        node = client.ros.node
        # The state (q and v, every 10th tick) rather than the 1 kHz solution: a client
        # decoding 1,000 messages a second would take the CPU the loop needs on two cores.
        # A NaN command cannot hide from it: it would stay in the integrated q.
        self._subs = [
            node.create_subscription(State, "/cartesian/state", self._on_solution, 100),
            node.create_subscription(Heartbeat, "/cartesian/heartbeat", self._on_beat, 10),
        ]
        self.errors = Topic(client, String, "/cartesian/errors", 1000)
        self.baseline = self.rate()

    def _on_solution(self, msg: State) -> None:
        with self._lock:
            self.solutions += 1
            values = list(msg.q) + list(msg.v)
            if not all(math.isfinite(v) for v in values):
                self.bad_solutions += 1

    def _on_beat(self, msg: Heartbeat) -> None:
        with self._lock:
            self.beats.append(msg)

    def close(self) -> None:
        for sub in self._subs:
            self.client.ros.node.destroy_subscription(sub)
        self.errors.close()

    def check(self) -> Heartbeat:
        """The loop kept running and safe through the attack, and keeps its rate after it."""
        assert wait_for(lambda: len(self.beats) >= 2, 10.0), "no heartbeat"
        with self._lock:
            beats = list(self.beats)
        assert self.bad_solutions == 0, f"{self.bad_solutions} solutions with NaN or inf"
        last = beats[-1]
        assert last.position_limit_violations == 0 and last.velocity_limit_violations == 0
        # Through the attack: never stopped (the single-process runtime shares one GIL with
        # the ROS threads, so periods of tens of ms occur even idle: issue "real-time core").
        worst = max(b.period_max for b in beats)
        assert worst < MAX_STALL, f"a period of {worst * 1e3:.0f} ms"
        ticks, span = last.tick - beats[0].tick, (len(beats) - 1) / HEARTBEAT_RATE
        self.attack_rate, self.worst_period = ticks / span, worst
        assert ticks > MIN_RATE_UNDER_ATTACK * RATE * span, f"{ticks} ticks in {span:.1f} s"
        # After it: the rate it had before (measured the same way, in the same run). On two
        # cores the loop shares the CPU with this client, which is still draining what the
        # attack made the server publish: a 2 s window varies by ±10 %. What must not happen
        # is a lasting loss (a leak or a stuck state in the tick path): no window recovers.
        rates = [self.rate()]
        while rates[-1] < RECOVERED * self.baseline and len(rates) < 10:
            rates.append(self.rate())
        print("rates after", [round(r) for r in rates], "baseline", round(self.baseline))
        best = max(rates)
        assert best > RECOVERED * self.baseline, f"{best:.0f} Hz after, {self.baseline:.0f} before"
        for text in (m.data for m in self.errors.wait(0, 0.1)):
            assert not any(leak in text for leak in LEAKS), text
        return self.beats[-1]

    def rate(self, seconds: float = 2.0) -> float:
        """Control ticks per wall-clock second over the next ``seconds`` (heartbeat stamps)."""
        assert wait_for(lambda: bool(self.beats), 10.0), "no heartbeat"
        first = self.beats[-1]
        time.sleep(seconds)
        last = self.beats[-1]
        stamp = lambda b: b.header.stamp.sec + 1e-9 * b.header.stamp.nanosec  # noqa: E731
        return (last.tick - first.tick) / max(stamp(last) - stamp(first), 1e-9)


def _failure(answer: Any) -> str:
    """A service answer's message; it must be a refusal that names the problem."""
    assert answer.success is False, answer
    message = str(answer.message)
    assert message and not any(leak in message for leak in LEAKS), message
    return message


def command(client: RosClient, text: str, timeout: float = 10.0) -> Any:
    return call_service(
        client, CommandSrv, "/cartesian/command", CommandSrv.Request(json=text), timeout
    )


def call_json(client: RosClient, method: str, task: str | None = None, **args: Any) -> Any:
    return command(client, json.dumps({"method": method, "task": task, "args": args}))


def _home_posture() -> dict[str, float]:
    """The Panda's home joint positions, by name."""
    panda = robot("panda")
    return dict(zip(panda.joint_names, panda.q_home.tolist(), strict=True))


def _moves(client: RosClient) -> None:
    """A valid reference still moves the task (2 cm away, and back).

    From where the attack left the arm first: valid inputs may have stretched it against a
    joint limit, where a Cartesian target can be a local minimum of the IK. The posture
    alone brings it home (the hand task off), then the hand holds there and moves.
    """
    hand = home(client)
    hand.set_active(False)
    posture = _home_posture()
    client.get_task("Postural").set_reference_posture(posture)
    names = list(posture)
    target = np.array(list(posture.values()))

    def joints() -> np.ndarray:
        state = client.get_state()
        return np.array([state.q[state.joint_names.index(n)] for n in names])

    assert wait_for(lambda: np.abs(joints() - target).max() < 0.01, 10.0), joints()
    hand.set_active(True)  # holds where it is
    start = hand.get_current_pose()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.02, -0.02]))
    hand.set_pose_reference(goal)
    assert hand.wait_reach(10.0)
    assert wait_for(lambda: _distance(hand, goal) < 2e-3, 5.0), _distance(hand, goal)
    hand.set_pose_reference(start)
    assert hand.wait_reach(10.0)


def _distance(hand: Any, target: pin.SE3) -> float:
    return float(np.linalg.norm(hand.get_current_pose().translation - target.translation))


# ---------------------------------------------------------------------- the known killers
def test_every_input_that_once_stopped_the_server_is_refused(
    client: RosClient, allowed: Path
) -> None:
    monitor = Monitor(client)
    hand = home(client)
    here = hand.get_current_pose()
    node = client.ros.node
    reference = matched(node.create_publisher(PoseStamped, "/cartesian/Hand/reference", 10))
    com = matched(node.create_publisher(PointStamped, "/cartesian/Com/reference", 10))
    for x in (1e4, 1e300, -1.7e308):  # a mm/m mix-up, and worse
        msg = pose_stamped(here)
        msg.pose.position.x = x
        reference.publish(msg)
        point = PointStamped()
        point.point.x = x
        com.publish(point)
        time.sleep(0.05)
    for limits in ("velocity", "acceleration"):
        message = _failure(
            call_json(client, f"set_{limits}_limits", "Hand", linear=1e-300, angular=1.0)
        )
        assert f"linear {limits} limit must be a finite number in" in message
    message = _failure(call_json(client, "set_jerk_limits", "Hand", linear=1.0, angular=1e300))
    assert "angular jerk limit must be" in message
    hand.set_pose_reference(pin.SE3(here.rotation, here.translation + [0.0, 0.0, -0.27]))
    assert hand.wait_reach(15.0)

    # the services thread: unencodable text, deep JSON, a parameter of an unknown type
    assert "unknown global command" in _failure(command(client, '{"method": "reset\\ud800"}'))
    deep = '{"method": "reset", "args": ' + "[" * 100_000 + "]" * 100_000 + "}"
    assert "nested" in _failure(command(client, deep))
    bad_type = Parameter(name="Hand.lambda", value=ParameterValue(type=42))
    empty = Parameter(name="", value=ParameterValue(type=3, double_value=0.1))
    answer = call_service(
        client,
        SetParameters,
        "/cartesian/set_parameters",
        SetParameters.Request(parameters=[bad_type, empty]),
    )
    reasons = [r.reason for r in answer.results]
    assert [r.successful for r in answer.results] == [False, False], reasons
    assert "type code 42" in reasons[0] and "a parameter name must be" in reasons[1]
    for value in (True, 1e300):
        kind = 1 if isinstance(value, bool) else 3
        param = Parameter(
            name="Hand.lambda",
            value=ParameterValue(type=kind, bool_value=value is True, double_value=float(value)),
        )
        answer = call_service(
            client,
            SetParameters,
            "/cartesian/set_parameters",
            SetParameters.Request(parameters=[param]),
        )
        assert not answer.results[0].successful and answer.results[0].reason

    # work in the control thread: sizes are bounded, long plans leave the tick
    pose = {"position": here.translation.tolist(), "quaternion": [0.0, 0.0, 0.0, 1.0]}
    many = [[0.01 * (i + 1), pose] for i in range(10_000)]
    message = _failure(call_json(client, "set_waypoints", "Hand", waypoints=many))
    assert "bytes (at most" in message  # 1.3 MB of JSON: refused before it is even parsed
    message = _failure(call_json(client, "set_waypoints", "Hand", waypoints=many[:1500]))
    assert "waypoints must have 1 to 1000 items, got 1500" in message
    goal = Reach.Goal(
        frames=[pose_stamped(here).pose] * 10_000, time=[0.01 * (i + 1) for i in range(10_000)]
    )
    assert "at most 1000 waypoints" in _reach_failure(client, goal)
    message = _failure(call_json(client, "set_weight", "Postural", weight=[1.0] * 5000))
    assert "weight must have 1 to 1000 items, got 5000" in message
    now = hand.get_current_pose()
    quaternion = pin.Quaternion(now.rotation)
    path = [
        [
            1.0 + 0.02 * i,
            {
                "position": (now.translation + [0.0, 0.0, 0.0005 * i]).tolist(),
                "quaternion": [quaternion.x, quaternion.y, quaternion.z, quaternion.w],
            },
        ]
        for i in range(300)
    ]  # 300 waypoints: about half a second of planning, off the control thread
    faults = monitor.beats[-1].faults
    answer = call_json(client, "set_waypoints", "Hand", waypoints=path)
    assert answer.success, answer.message
    assert hand.wait_reach(30.0)  # 7 s of motion; the loop may run slower than wall time
    beat = monitor.beats[-1]
    assert beat.faults == faults, beat.last_fault  # e.g. "waypoint plan late"
    for name in ("huge.yaml", "bomb.yaml", "a_folder.yaml"):
        started = time.monotonic()
        message = _failure(call_json(client, "load_controller", name="ik", stack=name))
        assert time.monotonic() - started < 2.0, name
        assert any(w in message for w in ("too large", "alias", "directory")), message

    # a swap that removes a task: references to it are refused, the streams keep working
    assert call_json(client, "load_controller", name="ik", stack="no_com.yaml").success
    point = PointStamped()
    point.point.z = 0.3
    com.publish(point)
    removed = lambda: any("unknown task 'Com'" in m.data for m in monitor.errors.wait(0, 0.1))  # noqa: E731
    assert wait_for(removed, 5.0), [m.data for m in monitor.errors.wait(0, 0.1)][-3:]
    assert call_json(client, "load_controller", name="ik", stack="with_com.yaml").success
    _moves(client)

    # a remote client reads nothing outside the allowed stacks, and learns nothing
    outside = ("/etc/passwd", "/nonexistent/file.yaml", str(ROOT / "stacks" / "g1.yaml"))
    refusals = [
        _failure(call_json(client, "load_controller", name="ik", stack=p)).replace(repr(p), "X")
        for p in outside
    ]
    assert "is not one this server may load" in refusals[0]
    assert refusals == [refusals[0]] * 3  # the same answer, whether the file exists or not

    # silently accepted before, and internal errors that leaked
    for text, words in (
        (
            {"method": "set_control_mode", "task": "Hand", "args": {"mode": "position\x00x"}},
            "control mode must be one of",
        ),
        ({"method": "set_lambda", "task": "Hand", "args": {"value": True}}, "lambda must be"),
        ({"method": "set_lambda", "task": "Hand", "args": {"value": 1e300}}, "lambda must be"),
        ({"method": "set_lambda", "task": "Hand", "args": {}}, "needs 'value'"),
        (
            {"method": "set_lambda", "task": "Hand", "args": {"value": 10**400}},
            "an integer of 401 digits",
        ),
        (
            {"method": "set_base_link", "task": "Hand", "args": {"base_link": 3}},
            "base_link must be a name",
        ),
        ({"method": "abort", "task": ""}, "a task name must be"),
    ):
        assert words in _failure(command(client, json.dumps(text))), text
    reference.publish(pose_stamped(here))
    node.destroy_publisher(reference)
    node.destroy_publisher(com)
    monitor.check()
    monitor.close()
    _moves(client)


def _reach_failure(client: RosClient, goal: Any) -> str:
    action = client.action_client("Hand")
    assert action.wait_for_server(timeout_sec=10.0)
    sent = action.send_goal_async(goal)
    assert wait_future(sent, 10.0)
    done = sent.result().get_result_async()
    assert wait_future(done, 30.0)
    result = done.result().result
    assert not result.success and not any(leak in result.message for leak in LEAKS)
    return str(result.message)


# ---------------------------------------------------------------------- the campaign
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e4, -1e4, 1e300, -1.7e308, 1e-300, 0.3, -0.3]),
    st.floats(-2.0, 2.0),
)
TEXT = st.one_of(
    st.text(max_size=40),
    st.sampled_from(["", "world", "panda_link0", "panda_link99", "ci/world", "\x00", "\ud800",
                     "position", "velocity", "disabled", "a" * 5000]),
)  # fmt: skip
# What a ROS string can carry (rclpy cannot even send a lone surrogate; JSON can).
MSG_TEXT = TEXT.filter(lambda t: t.encode("utf-8", "ignore").decode("utf-8") == t)
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | FLOATS.filter(math.isfinite) | st.integers() | TEXT,
    lambda children: st.lists(children, max_size=5) | st.dictionaries(TEXT, children, max_size=5),
    max_leaves=20,
)
METHODS = st.sampled_from(sorted(TASK_METHODS) + sorted(GLOBAL_METHODS)) | TEXT
TASKS = st.sampled_from(["Hand", "Postural", "Com", None]) | TEXT


def _arg_values(method: str) -> Any:
    names = list(TASK_METHODS.get(method, GLOBAL_METHODS.get(method, {}))) or ["x"]
    return st.dictionaries(st.sampled_from(names) | TEXT, JSON_VALUES, max_size=3)


@st.composite
def inputs(draw: Any) -> tuple[str, Any]:
    """One input for one endpoint."""
    kind = draw(st.sampled_from([
        "pose", "twist", "point", "posture", "active", "mode", "base", "command", "json",
        "parameter", "load", "reach", "properties", "reset",
    ]))  # fmt: skip
    if kind == "pose":
        msg = PoseStamped()
        msg.header.frame_id = draw(st.sampled_from(["", "world", "x"]))
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = (draw(FLOATS) for _ in range(7))
        return kind, msg
    if kind == "twist":
        msg = TwistStamped()
        msg.header.frame_id = draw(st.sampled_from(["", "world", "panda_link3", "nowhere"]))
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (
            draw(FLOATS) for _ in range(6)
        )
        return kind, msg
    if kind == "point":
        msg = PointStamped()
        msg.point.x, msg.point.y, msg.point.z = (draw(FLOATS) for _ in range(3))
        return kind, msg
    if kind == "posture":
        names = draw(
            st.lists(
                st.sampled_from(["panda_joint1", "panda_joint4", "elbow", ""]) | MSG_TEXT,
                max_size=4,
            )
        )
        return kind, JointState(name=names, position=draw(st.lists(FLOATS, max_size=4)))
    if kind == "active":
        return kind, SetBool.Request(data=draw(st.booleans()))
    if kind == "mode":
        return kind, SetControlMode.Request(ctrl_mode=draw(MSG_TEXT))
    if kind == "base":
        return kind, SetBaseLink.Request(base_link=draw(MSG_TEXT))
    if kind == "command":
        method = draw(METHODS)
        data = {"method": method, "task": draw(TASKS), "args": draw(_arg_values(method))}
        return kind, json.dumps(data)
    if kind == "json":
        return kind, json.dumps(draw(JSON_VALUES))
    if kind == "parameter":
        name = draw(
            st.sampled_from(
                [
                    "Hand.lambda",
                    "Hand.weight",
                    "Hand.active",
                    "Hand.control_mode",
                    "Postural.lambda",
                    "",
                ]
            )
            | MSG_TEXT
        )
        value = ParameterValue(type=draw(st.integers(0, 255)))
        value.double_value = draw(FLOATS.filter(math.isfinite))
        value.bool_value = draw(st.booleans())
        value.string_value = draw(MSG_TEXT)
        return kind, Parameter(name=name, value=value)
    if kind == "load":
        return kind, LoadController.Request(
            controller_name=draw(st.sampled_from(["ik", "wheeled", ""]) | MSG_TEXT)
        )
    if kind == "reach":
        n = draw(st.integers(0, 6))
        frames = []
        for _ in range(n):
            msg = PoseStamped()
            p, o = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z = (draw(FLOATS) for _ in range(3))
            o.x, o.y, o.z, o.w = (draw(FLOATS) for _ in range(4))
            frames.append(msg.pose)
        times = draw(st.lists(FLOATS, min_size=0, max_size=6))
        return kind, Reach.Goal(frames=frames, time=times, incremental=draw(st.booleans()))
    return kind, None


class Campaign:
    """Sends one generated input to its endpoint; counts refusals."""

    def __init__(self, client: RosClient) -> None:
        self.client = client
        node = client.ros.node
        self.publishers = {
            "pose": node.create_publisher(PoseStamped, "/cartesian/Hand/reference", 100),
            "twist": node.create_publisher(TwistStamped, "/cartesian/Hand/velocity_reference", 100),
            "point": node.create_publisher(PointStamped, "/cartesian/Com/reference", 100),
            "posture": node.create_publisher(JointState, "/cartesian/Postural/reference", 100),
        }
        services = {
            "active": (SetBool, "/cartesian/Hand/set_active"),
            "mode": (SetControlMode, "/cartesian/Hand/set_control_mode"),
            "base": (SetBaseLink, "/cartesian/Hand/set_base_link"),
            "command": (CommandSrv, "/cartesian/command"),
            "json": (CommandSrv, "/cartesian/command"),
            "parameter": (SetParameters, "/cartesian/set_parameters"),
            "load": (LoadController, "/cartesian/load_controller"),
            "properties": (Trigger, "/cartesian/reset"),
            "reset": (Trigger, "/cartesian/reset"),
        }
        self.clients = {}
        for kind, (srv, name) in services.items():
            service = node.create_client(srv, name)
            assert service.wait_for_service(timeout_sec=10.0), name
            self.clients[kind] = (srv, service)
        self.action = client.action_client("Hand")
        assert self.action.wait_for_server(timeout_sec=10.0)
        self.sent = 0
        self.refused = 0

    def send(self, kind: str, value: Any) -> None:
        self.sent += 1
        if kind in self.publishers:
            self.publishers[kind].publish(value)
            return
        if kind == "reach":
            sent = self.action.send_goal_async(value)
            assert wait_future(sent, 10.0), "the reach action did not answer"
            handle = sent.result()
            handle.cancel_goal_async()  # do not wait for real motions
            return
        srv, service = self.clients[kind]
        if kind in ("command", "json"):
            request = srv.Request(json=value)
        elif kind == "parameter":
            request = srv.Request(parameters=[value])
        elif kind in ("properties", "reset"):
            request = srv.Request()
        else:
            request = value
        future = service.call_async(request)
        assert wait_future(future, 10.0), f"{kind}: no answer within 10 s"
        answer = future.result()
        texts = (
            [r.reason for r in answer.results]
            if kind == "parameter"
            else [getattr(answer, "message", "")]
        )
        for text in texts:
            assert not any(leak in text for leak in LEAKS), (kind, value, text)
        failed = (
            any(not r.successful for r in answer.results)
            if kind == "parameter"
            else not getattr(answer, "success", True)
        )
        if failed:
            self.refused += 1
            assert all(texts), (kind, value, "a refusal without a message")

    def close(self) -> None:
        node = self.client.ros.node
        for publisher in self.publishers.values():
            node.destroy_publisher(publisher)
        for _, service in self.clients.values():
            node.destroy_client(service)


def test_a_generated_campaign_finds_no_death_no_leak_no_nan(client: RosClient) -> None:
    home(client)
    monitor = Monitor(client)
    campaign = Campaign(client)
    since = time.monotonic()

    @settings(
        max_examples=CAMPAIGN,
        deadline=None,
        derandomize=True,  # the same inputs on every run: CI is reproducible
        suppress_health_check=list(HealthCheck),
        database=None,
    )
    @given(inputs())
    def attack(item: tuple[str, Any]) -> None:
        campaign.send(*item)

    attack()
    campaign.close()
    assert campaign.sent >= CAMPAIGN and campaign.refused > CAMPAIGN // 4
    last = monitor.check()
    monitor.close()
    print(
        f"{campaign.sent} inputs in {time.monotonic() - since:.1f} s, {campaign.refused} refused;"
        f" loop under attack {monitor.attack_rate:.0f} Hz, longest period "
        f"{monitor.worst_period * 1e3:.1f} ms; after {monitor.baseline:.0f} Hz before; "
        f"faults {last.faults} ({last.last_fault})"
    )
    _moves(client)
