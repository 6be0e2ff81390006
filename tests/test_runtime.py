"""The threaded runtime: commands cross to the loop through the queue; clients see snapshots."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_HAND_STACK

from cartesio_cli.errors import CartesioError
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

PANDA = PANDA_HAND_STACK


@pytest.fixture
def runner():  # type: ignore[no-untyped-def]
    session = Session.build(problem_from_dict(PANDA))
    runner = RealtimeRunner(session.loop)
    runner.start()
    yield runner
    runner.stop()
    assert runner.error is None


def test_a_client_moves_a_task_through_the_running_loop(runner: RealtimeRunner) -> None:
    client = CartesianClient(LocalTransport(runner))
    hand = client.get_task("Hand")
    start = hand.get_current_pose()
    goal = pin.SE3(start.rotation, start.translation + [0.05, 0.0, -0.05])
    hand.set_pose_reference(goal)
    assert hand.get_task_state() == "reaching"
    assert hand.wait_reach(5.0)
    assert np.linalg.norm(hand.get_current_pose().translation - goal.translation) < 1e-4
    timing = runner.timing.summary()
    assert timing.ticks > 100 and timing.compute_p50 < runner.loop.dt


def test_bad_commands_fail_with_a_clear_error_and_the_loop_keeps_running(
    runner: RealtimeRunner,
) -> None:
    client = CartesianClient(LocalTransport(runner))
    hand = client.get_task("Hand")
    before = hand.get_pose_reference()[0]
    with pytest.raises(CartesioError, match="not unit"):
        client.call(
            Command(
                "set_pose_reference",
                "Hand",
                {"pose": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 2]}},
            )
        )
    with pytest.raises(CartesioError, match="unknown task 'Hnd'"):
        client.call(Command("abort", "Hnd"))
    with pytest.raises(CartesioError, match="unknown task command 'fly'"):
        client.call(Command("fly", "Hand"))
    ticks = runner.loop.ticks
    runner.wait_for_tick(ticks + 20, 2.0)
    assert runner.running and np.allclose(
        hand.get_pose_reference()[0].homogeneous, before.homogeneous
    )


def test_commands_from_many_threads_are_all_applied_in_the_loop_thread(
    runner: RealtimeRunner,
) -> None:
    seen: list[str] = []
    runner.loop.command_listeners.append(
        lambda t, c, e: seen.append(threading.current_thread().name)
    )
    client = CartesianClient(LocalTransport(runner))

    def send() -> None:
        for _ in range(10):
            client.call(Command("set_lambda", "Hand", {"value": 0.2}))

    threads = [threading.Thread(target=send) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(seen) == 40 and set(seen) == {"cartesio-control"}


def test_command_json_round_trip() -> None:
    command = Command(
        "set_waypoints",
        "Hand",
        {"waypoints": [[1.0, {"position": [0, 0, 1], "quaternion": [0, 0, 0, 1]}]]},
        "ros",
    )
    assert Command.from_json(command.to_json()) == command


def test_timing_stats_keep_the_last_window_in_order() -> None:
    from cartesio_cli.runtime.runner import TimingStats

    stats = TimingStats(0.001, window=4)
    for k in range(6):
        stats.record(k * 0.0011, k * 1e-4)  # periods of 1.1 ms, one tick over budget
    np.testing.assert_allclose(stats.computes, [2e-4, 3e-4, 4e-4, 5e-4])
    np.testing.assert_allclose(stats.periods, [0.0011] * 4)
    summary = stats.summary()
    assert summary.ticks == 6 and summary.overruns == 0
    assert summary.jitter_rms == pytest.approx(1e-4)


class _Failing:
    """A feedback module whose update raises after a few ticks (a bug in user code)."""

    name = "failing"

    def __init__(self, after: int) -> None:
        self.after, self.ticks = after, 0

    def update(self, ci, state, dt):  # type: ignore[no-untyped-def]
        self.ticks += 1
        if self.ticks > self.after:
            raise RuntimeError("boom in tick")


def test_a_failing_feedback_module_is_switched_off_and_counted_and_the_loop_goes_on() -> None:
    session = Session.build(problem_from_dict(PANDA))
    module = _Failing(after=20)
    session.loop.modules.append(module)
    runner = RealtimeRunner(session.loop)
    runner.start()
    try:
        assert runner.wait_for_tick(300, 5.0) is not None and runner.error is None
        faults = session.loop.faults
        assert faults.count == 1 and module.ticks == 21  # raised once, then never run again
        assert "feedback module 'failing': RuntimeError: 'boom in tick'" in faults.last
        client = CartesianClient(LocalTransport(runner))
        hand = client.get_task("Hand")
        goal = hand.get_current_pose()
        goal.translation = goal.translation + np.array([0.0, 0.0, -0.02])
        hand.set_pose_reference(goal)
        assert hand.wait_reach(5.0)
        assert np.linalg.norm(hand.get_current_pose().translation - goal.translation) < 1e-3
    finally:
        runner.stop()


class _FailingBackend:
    """A robot whose driver breaks after a few ticks (the loop cannot go on without it)."""

    def __init__(self, inner: Any, after: int) -> None:
        self.inner, self.after, self.steps = inner, after, 0
        self.name = inner.name

    def read(self) -> Any:
        return self.inner.read()

    def write(self, q: Any, v: Any) -> None:
        self.inner.write(q, v)

    def step(self, dt: float) -> None:
        self.steps += 1
        if self.steps > self.after:
            raise RuntimeError("boom in the driver")
        self.inner.step(dt)


def test_a_loop_that_died_says_why_to_its_clients() -> None:
    session = Session.build(problem_from_dict(PANDA))
    session.loop.backend = _FailingBackend(session.loop.backend, after=20)
    runner = RealtimeRunner(session.loop)
    runner.start()
    try:
        client = CartesianClient(LocalTransport(runner))
        assert runner.wait_for_tick(10_000, 2.0) is None  # returns once the loop died
        assert isinstance(runner.error, RuntimeError)
        with pytest.raises(CartesioError, match="the control loop stopped: RuntimeError: boom"):
            client.get_task("Hand").set_pose_reference(pin.SE3.Identity())
        with pytest.raises(CartesioError, match="the control loop stopped"):
            client.transport.wait_for_tick(10_000, 0.1)
    finally:
        runner.stop()
