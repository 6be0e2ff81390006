"""One task API (cartesio_cli/interface/task_api.py) and every client of it agree.

Statically: each kind's protocol is implemented with the same parameters by its in-process
handle, the threaded and the ROS 2 proxies, and the REPL variable forwards it; the runtime's
command table is the protocols' commands. Behaviourally: one script per kind of reference
calls every method of that kind through each client — in-process handles, a threaded loop's
client, its REPL variables and a ROS 2 server in another process — and checks what each call
did, so a method that exists but does something else (or nothing) on one client fails too.
"""

from __future__ import annotations

import inspect
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface import task_api
from cartesio_cli.interface.handles import HANDLES, IN_PROCESS_ONLY
from cartesio_cli.repl.tasks import PROXY_METHODS, make_task_var
from cartesio_cli.runtime.client import CartesianClient, LocalTransport, TaskProxy
from cartesio_cli.runtime.commands import TASK_METHODS
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict
from cartesio_cli.stack.registry import Reference, reference_of

# One task of every kind of reference, on the Panda.
STACK: dict[str, Any] = {
    "robot": str(ROOT / "robots" / "panda.yaml"),
    "stack": [["Hand"], ["Look", "Com", "HandXY"], ["Postural"]],
    "constraints": ["JointLimits"],
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.2},
    "Look": {"type": "Gaze", "distal_link": "panda_hand", "lambda": 0.05},
    "Com": {"type": "Com", "lambda": 0.05, "weight": 0.1},
    "HandXY": {"type": "Subtask", "task": "Hand", "indices": [0, 1], "lambda": 0.1},
    "Postural": {"type": "Postural", "lambda": 0.01},
    "JointLimits": {"type": "JointLimits"},
}
TASKS = {"Hand": Reference.POSE, "Look": Reference.GAZE, "Com": Reference.POINT}
TASKS |= {"HandXY": Reference.NONE, "Postural": Reference.POSTURE}


def _parameters(method: Callable[..., Any]) -> list[tuple[str, Any]]:
    signature = inspect.signature(method)
    values = list(signature.parameters.values())
    if values and values[0].name == "self":
        values = values[1:]
    return [(p.name, p.default) for p in values]


# ---------------------------------------------------------------------- the protocols
def test_the_stack_covers_every_kind_of_reference() -> None:
    assert set(TASKS.values()) == set(Reference) == set(task_api.API_BY_REFERENCE)
    for name, reference in TASKS.items():
        assert reference_of(STACK[name]["type"]) is reference


@pytest.mark.parametrize("reference", list(Reference))
def test_each_handle_implements_its_kinds_api_with_the_same_parameters(
    reference: Reference,
) -> None:
    handle = HANDLES[reference]
    for name, signature in task_api.api_methods(task_api.API_BY_REFERENCE[reference]).items():
        method = getattr(handle, name, None)
        assert callable(method), f"{handle.__name__} lacks {name}"
        assert _parameters(method) == task_api.parameters(signature), (handle.__name__, name)


@pytest.mark.parametrize("reference", list(Reference))
def test_a_handle_has_no_public_method_outside_the_api(reference: Reference) -> None:
    handle = HANDLES[reference]
    api = set(task_api.api_methods(task_api.API_BY_REFERENCE[reference]))
    public = {n for n, m in inspect.getmembers(handle, inspect.isfunction) if n[0] != "_"}
    assert public - api - IN_PROCESS_ONLY == set(), "add it to interface/task_api.py"


def _proxy_classes() -> list[type]:
    classes: list[type] = [TaskProxy]
    try:
        from cartesio_cli.ros.client import RosTaskProxy
    except ImportError:  # the ROS 2 wheels are not installed
        return classes
    return [*classes, RosTaskProxy]


@pytest.mark.parametrize("proxy", _proxy_classes(), ids=lambda c: c.__name__)
def test_the_proxies_implement_every_kinds_api_with_the_same_parameters(proxy: type) -> None:
    for name, signature in task_api.all_methods().items():
        method = getattr(proxy, name, None)
        assert callable(method), f"{proxy.__name__} lacks {name}"
        assert _parameters(method) == task_api.parameters(signature), (proxy.__name__, name)


def test_the_command_table_is_the_apis_commands() -> None:
    commands = task_api.commands()
    assert set(TASK_METHODS) == set(commands)
    for name, signature in commands.items():
        assert list(TASK_METHODS[name]) == [p for p, _ in task_api.parameters(signature)]
        for parameter, default in task_api.parameters(signature):
            assert TASK_METHODS[name][parameter].required is (default is inspect.Parameter.empty)
    queries = set(task_api.all_methods()) - set(commands)
    assert {"get_active", "get_pose_reference", "wait_reach"} <= queries


def test_the_repl_variables_offer_every_api_method() -> None:
    assert set(PROXY_METHODS) == set(task_api.all_methods())


# ---------------------------------------------------------------------- the script
def _at_rest(task: Any, joint_speed: Callable[[], float] | None, timeout: float = 10.0) -> None:
    """Wait until the whole robot has stopped (``joint_speed()``: its fastest joint, rad/s);
    at once offline (no time passes there), or without a way to ask."""
    if joint_speed is None:
        return
    deadline = time.monotonic() + timeout
    while joint_speed() > 1e-7:
        if time.monotonic() > deadline:
            pytest.fail(f"the robot still moves {timeout:g} s after task '{task.name}' reached")
        time.sleep(0.02)


def _others_off(client: Any, name: str) -> list[Any]:
    """Every other active task of ``client``'s running loop, switched off (none offline)."""
    if client is None:
        return []
    others = [client.get_task(n) for n in client.get_task_list() if n != name]
    others = [t for t in others if t.get_active()]
    for other in others:
        other.set_active(False)
    return others


def exercise(
    task: Any,
    reference: Reference,
    joint_speed: Callable[[], float] | None = None,
    client: Any = None,
) -> None:
    """Call every method of ``reference``'s API on ``task`` and check what each did
    (``joint_speed``: the running robot's fastest joint, to wait for rest; ``client``: the
    running loop's, to hold the other tasks still)."""
    assert task.kind == STACK[task.name]["type"]
    _every_task(task)
    if reference is Reference.POSE:
        assert task.get_distal_link() == STACK[task.name]["distal_link"]
        base = task.get_base_link()
        # Re-expressed in a moving link, a reference moves with it: expressed in panda_link3,
        # the task leaves the joints below it free, and the lower levels would move them (and
        # the reference) between the two calls. With them off, nothing moves the robot.
        others = _others_off(client, task.name)
        _at_rest(task, joint_speed)
        before = task.get_pose_reference()[0]
        task.set_base_link("panda_link3")
        assert task.get_base_link() == "panda_link3"
        task.set_base_link(base)
        assert task.get_base_link() == base
        after = task.get_pose_reference()[0]
        for other in others:
            other.set_active(True)
        assert np.allclose(after.homogeneous, before.homogeneous, atol=1e-9)
    if reference in (Reference.POSE, Reference.GAZE, Reference.POINT):
        _motion(task)
    if reference is Reference.POINT:
        position = task.get_current_position()
        assert position.shape == (3,)
        assert np.allclose(position, task.get_current_pose().translation)
        task.set_position_reference(position + [0.0, 0.0, 0.01])
        assert task.get_task_state() == "reaching"
        assert task.get_position_reference().shape == (3,)
        task.abort()
    if reference is Reference.POSTURE:
        reference_posture = task.get_reference_posture()
        assert "panda_joint4" in reference_posture
        goal = reference_posture["panda_joint4"] + 0.01
        task.set_reference_posture({"panda_joint4": goal})
        assert task.get_reference_posture()["panda_joint4"] == pytest.approx(goal)
    _refuses_what_it_lacks(task, reference)


def _every_task(task: Any) -> None:
    task.set_lambda(0.3)
    assert task.get_lambda() == pytest.approx(0.3)
    rows = len(task.get_weight())
    task.set_weight(2.0)
    assert np.all(task.get_weight() == 2.0)
    task.set_weight([1.0] * rows)
    assert np.all(task.get_weight() == 1.0)
    assert task.get_task_error().shape == (rows,)
    task.set_active(False)
    assert task.get_active() is False
    task.set_active(True)
    assert task.get_active() is True


def _motion(task: Any) -> None:
    base = task.get_base_link()
    reference, twist = task.get_pose_reference()
    assert isinstance(reference, pin.SE3) and twist.shape == (6,)
    task.set_velocity_limits(0.5, 1.0)
    task.set_acceleration_limits(2.0, 4.0)
    task.set_jerk_limits(20.0, 40.0)
    assert isinstance(task.get_current_pose(), pin.SE3)
    # 1 cm from the reference (for a gaze, the point looked at: not the link's pose)
    target = pin.SE3(reference.rotation, reference.translation + [0.0, 0.0, 0.01])
    task.set_pose_reference(target)
    assert task.get_task_state() == "reaching"
    assert task.wait_reach(0.0) is False
    task.abort()
    task.set_waypoints([(0.5, target)])
    assert task.get_task_state() == "reaching"
    task.set_waypoints([(0.5, pin.SE3.Identity())], incremental=True)
    task.abort()
    task.set_control_mode("velocity")
    assert task.get_control_mode() == "velocity"
    task.set_velocity_reference([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    task.set_velocity_reference([0.0, 0.0, 0.01, 0.0, 0.0, 0.0], frame=base)
    assert task.get_task_state() == "reaching"
    task.set_control_mode("position")
    assert task.get_control_mode() == "position"


def _refuses_what_it_lacks(task: Any, reference: Reference) -> None:
    """A method of another kind is refused, naming the task's kind."""
    offered = set(task_api.api_methods(task_api.API_BY_REFERENCE[reference]))
    calls = {
        "set_base_link": ("panda_link3",),
        "set_position_reference": ([0.0, 0.0, 0.5],),
        "set_reference_posture": ({"panda_joint4": -2.0},),
    }
    for method, args in calls.items():
        if method not in offered and hasattr(task, method):  # a proxy: the controller refuses
            with pytest.raises(CartesioError, match=f"a {task.kind} task"):
                getattr(task, method)(*args)


# ---------------------------------------------------------------------- the clients
@pytest.fixture(scope="module")
def threaded() -> Iterator[CartesianClient]:
    session = Session.build(problem_from_dict(STACK))
    runner = RealtimeRunner(session.loop)
    runner.start()
    try:
        yield CartesianClient(LocalTransport(runner))
    finally:
        runner.stop()
        session.close()


@pytest.mark.parametrize("name", list(TASKS))
def test_in_process_handles_do_what_the_api_says(name: str) -> None:
    session = Session.build(problem_from_dict(STACK))
    session.step()
    exercise(session.controller.get_task(name), TASKS[name])
    session.close()


def _speed(client: Any) -> float:
    """The running robot's fastest joint velocity (rad/s, m/s)."""
    return float(np.abs(client.get_solution()).max())


@pytest.mark.parametrize("name", list(TASKS))
def test_a_threaded_loops_client_does_what_the_api_says(
    threaded: CartesianClient, name: str
) -> None:
    exercise(threaded.get_task(name), TASKS[name], lambda: _speed(threaded), threaded)


@pytest.mark.parametrize("name", list(TASKS))
def test_the_repl_variables_do_what_the_api_says(threaded: CartesianClient, name: str) -> None:
    exercise(
        make_task_var(threaded.get_task(name), threaded),
        TASKS[name],
        lambda: _speed(threaded),
        threaded,
    )


def test_a_ros_client_does_what_the_api_says(tmp_path: Path) -> None:
    pytest.importorskip("rclpy", reason="the ROS 2 wheels are not installed")
    from ros_harness import connected, server_process, use_ros_env

    domain_id = 1 + (os.getpid() + 37) % 100
    use_ros_env(tmp_path, domain_id)
    with server_process(tmp_path, domain_id, STACK), connected(domain_id) as client:
        for name, reference in TASKS.items():
            exercise(client.get_task(name), reference, lambda: _speed(client), client)
