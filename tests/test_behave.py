"""Behaviour toolkit on the kinematic Panda: states, outcomes, failures, timeouts, CLI."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import typer
from conftest import PANDA_HAND_STACK
from typer.testing import CliRunner

from cartesio_cli.behave import (
    Behaviour,
    BehaviourError,
    ClientRobot,
    InProcessRobot,
    Robot,
    State,
    change_base_link,
    check_behaviour,
    hold,
    load_behaviour,
    load_controller,
    reach_pose,
    rotation_between,
    run_behaviour,
    set_posture,
    wait_for,
)
from cartesio_cli.behave.cli import behave
from cartesio_cli.errors import CartesioError
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict


def panda_robot(rate: float = 500.0) -> InProcessRobot:
    return InProcessRobot(Session.build(problem_from_dict(PANDA_HAND_STACK), rate=rate))


def shifted(pose: pin.SE3, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> pin.SE3:
    return pin.SE3(pose.rotation, pose.translation + np.array([dx, dy, dz]))


class Wave(Behaviour):
    """Hand up 5 cm, then back down (each in 1 s)."""

    up = State(initial=True)
    down = State()
    done = State(final=True)
    failed = State(final=True)

    succeeded = up.to(down) | down.to(done)
    aborted = failed.from_.any()

    dz = 0.05
    duration = 1.0

    def do_up(self, robot: Robot) -> None:
        hand = robot.task("Hand")
        self.start = hand.get_pose_reference()[0]
        reach_pose(robot, hand, shifted(self.start, dz=self.dz), self.duration, tolerance=1e-3)

    def do_down(self, robot: Robot) -> None:
        error, _ = reach_pose(robot, "Hand", self.start, 1.0, tolerance=1e-3)
        self.metrics["final error (m)"] = error


def test_a_behaviour_runs_its_states_in_control_time_and_records_the_transitions() -> None:
    robot = panda_robot()
    seen: list[str] = []
    result = run_behaviour(Wave(), robot, [lambda t: seen.append(t.target)])
    assert result.success and result.final_state == "done" and result.message is None
    assert [t.source for t in result.transitions] == ["up", "down"]
    assert seen == ["down", "done"]
    # each motion takes its 1 s (the second one starts at t > 0), plus a few ticks to settle
    for transition in result.transitions:
        assert 1.0 <= transition.duration < 1.3, transition
    assert result.duration == pytest.approx(robot.time)
    assert result.metrics["final error (m)"] < 1e-3


def test_an_unreachable_pose_ends_in_the_failure_state_with_the_task_named() -> None:
    robot = panda_robot()
    result = run_behaviour(Wave(dz=1.5, duration=3.0), robot)  # 1.5 m up: out of reach
    assert not result.success and result.final_state == "failed"
    assert result.message is not None
    assert "up: " in result.message and "task 'Hand'" in result.message
    assert "out of reach" in result.message
    assert robot.time < 8.0  # bounded: motion, settle, give up


class Branching(Behaviour):
    """Retries its first state once through a custom outcome."""

    first = State(initial=True)
    second = State()
    done = State(final=True)
    failed = State(final=True)

    succeeded = first.to(second) | second.to(done)
    retry = second.to(first)
    aborted = failed.from_.any()

    def do_first(self, robot: Robot) -> None:
        self.metrics["first"] = self.metrics.get("first", 0) + 1
        hold(robot, 0.1)

    def do_second(self, robot: Robot) -> str | None:
        return "retry" if self.metrics["first"] < 2 else None


def test_outcomes_choose_the_transition() -> None:
    result = run_behaviour(Branching(), panda_robot())
    assert result.success
    assert [t.event for t in result.transitions] == ["succeeded", "retry", "succeeded", "succeeded"]
    assert result.metrics["first"] == 2


class Broken(Behaviour):
    """Every way a state can go wrong, chosen by ``mode``."""

    work = State(initial=True)
    done = State(final=True)
    failed = State(final=True)

    succeeded = work.to(done)
    aborted = failed.from_.any()
    mode = "bug"

    def do_work(self, robot: Robot) -> str | None:
        if self.mode == "bug":
            return str(1 / 0)
        if self.mode == "outcome":
            return "jump"
        if self.mode == "wait":
            wait_for(robot, lambda: False, 0.2, "a miracle")
        if self.mode == "budget":
            wait_for(robot, lambda: False, 1e6, "forever")
        if self.mode == "controller":
            load_controller(robot, "warp-drive")
        return None


@pytest.mark.parametrize(
    ("mode", "words"),
    [
        ("bug", "work: ZeroDivisionError: division by zero"),
        ("outcome", "outcome 'jump' has no transition (allowed: succeeded, aborted)"),
        ("wait", "timed out after 0.2 s waiting for a miracle"),
        ("budget", "ran out of its 2 s budget"),
        ("controller", "cannot load controller 'warp-drive': unknown controller"),
    ],
)
def test_failures_become_the_failure_transition_with_a_clear_message(
    mode: str, words: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(Broken, "budget", 2.0)
    result = run_behaviour(Broken(mode=mode), panda_robot())
    assert result.final_state == "failed" and not result.success
    assert result.message is not None and words in result.message, result.message
    assert (result.traceback is not None) == (mode == "bug")


def test_badly_defined_behaviours_are_rejected_with_what_is_missing() -> None:
    class NoFailure(Behaviour):
        a = State(initial=True)
        done = State(final=True)
        succeeded = a.to(done)

        def do_a(self, robot: Robot) -> None:
            pass

    class NoAbort(Behaviour):
        a = State(initial=True)
        done = State(final=True)
        failed = State(final=True)
        succeeded = a.to(done)
        other = a.to(failed)

        def do_a(self, robot: Robot) -> None:
            pass

    class NoMethod(Behaviour):
        a = State(initial=True)
        done = State(final=True)
        failed = State(final=True)
        succeeded = a.to(done)
        aborted = failed.from_.any()

    for cls, words in (
        (NoFailure, "needs a final failure state"),
        (NoAbort, "state 'a' has no 'aborted' transition"),
        (NoMethod, "state 'a' has no do_a(self, robot) method"),
    ):
        with pytest.raises(CartesioError, match=re.escape(words)):
            check_behaviour(cls)
    with pytest.raises(CartesioError, match="has no option 'speed'"):
        Wave(speed=2.0)


def test_posture_base_link_and_controller_steps() -> None:
    robot = panda_robot()
    moved = set_posture(robot, "Postural", {"panda_joint3": 0.4}, settle=1.0)
    assert abs(moved["panda_joint3"]) > 0.01  # as far as the hand task's null space allows
    with pytest.raises(BehaviourError, match="outside its limits"):
        set_posture(robot, "Postural", {"panda_joint4": 5.0})
    with pytest.raises(BehaviourError, match="panda_joint1"):  # the hand task holds it back
        set_posture(robot, "Postural", {"panda_joint1": 1.5}, settle=0.5, tolerance=0.01)
    hand = robot.task("Hand")
    before = robot.frame_pose("panda_hand_tcp")
    change_base_link(robot, hand, "panda_link0")
    assert hand.get_base_link() == "panda_link0"
    with pytest.raises(BehaviourError, match="unknown base link 'panda_link99'"):
        change_base_link(robot, hand, "panda_link99")
    hold(robot, 0.2)
    after = robot.frame_pose("panda_hand_tcp")
    assert np.linalg.norm(after.translation - before.translation) < 0.02
    load_controller(robot, "ik", settle=0.1)
    assert robot.controller_name == "ik" and "Hand" in robot.task_names()


def test_rotation_between_directions() -> None:
    for u, v in (([1, 0, 0], [0, 1, 0]), ([0, 0, 1], [0.2, -0.3, 1.0]), ([1, 0, 0], [-1, 0, 0])):
        rotation = rotation_between(u, v)
        expected = np.asarray(v, dtype=float) / np.linalg.norm(v)
        np.testing.assert_allclose(
            rotation @ (np.asarray(u) / np.linalg.norm(u)), expected, atol=1e-12
        )
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert math.isclose(np.trace(rotation_between([1, 0, 0], [1, 0, 0])), 3.0)


def test_the_same_behaviour_runs_against_a_client_of_a_running_loop() -> None:
    session = Session.build(problem_from_dict(PANDA_HAND_STACK), rate=500.0)
    runner = RealtimeRunner(session.loop)
    runner.start()
    try:
        robot = ClientRobot(CartesianClient(LocalTransport(runner)))
        result = run_behaviour(Wave(), robot)
    finally:
        runner.stop()
    assert runner.error is None
    assert result.success, result.message
    assert all(0.9 <= t.duration < 2.5 for t in result.transitions), result.transitions


BEHAVIOUR_FILE = """
    from cartesio_cli.behave import Behaviour, State, reach_pose
    import pinocchio as pin

    class Nod(Behaviour):
        '''Nods the Panda's hand.'''

        stack = "{stack}"
        rate = 250.0

        nod = State(initial=True)
        done = State(final=True)
        failed = State(final=True)
        succeeded = nod.to(done)
        aborted = failed.from_.any()

        def do_nod(self, robot):
            hand = robot.task("EndEffector")
            pose = hand.get_pose_reference()[0]
            goal = pin.SE3(pose.rotation, pose.translation + [0.0, 0.0, {dz}])
            reach_pose(robot, hand, goal, {duration})
"""


def write_behaviour(tmp_path: Path, dz: float, duration: float = 0.5) -> Path:
    stack = Path(__file__).resolve().parents[1] / "stacks" / "panda.yaml"
    path = tmp_path / "nod.py"
    text = BEHAVIOUR_FILE.format(stack=stack, dz=dz, duration=duration)
    path.write_text(textwrap.dedent(text))
    return path


def test_behaviour_files_load_with_clear_errors(tmp_path: Path) -> None:
    cls = load_behaviour(write_behaviour(tmp_path, 0.02))
    assert cls.__name__ == "Nod" and cls.rate == 250.0
    broken = tmp_path / "broken.py"
    broken.write_text("import math\n\nx = math.nope\n")
    with pytest.raises(CartesioError, match=r"broken.py:3: cannot load the behaviour: Attr"):
        load_behaviour(broken)
    empty = tmp_path / "empty.py"
    empty.write_text("X = 1\n")
    with pytest.raises(CartesioError, match="expected one Behaviour subclass"):
        load_behaviour(empty)
    with pytest.raises(CartesioError, match="behaviour file not found"):
        load_behaviour(tmp_path / "missing.py")


def cli_app() -> typer.Typer:
    app = typer.Typer()
    app.command()(behave)
    app.command("noop")(lambda: None)  # two commands: `behave` stays a subcommand
    return app


def test_the_behave_command_reports_success_and_failure(tmp_path: Path) -> None:
    runner = CliRunner()
    ok = runner.invoke(
        cli_app(), ["behave", str(write_behaviour(tmp_path, 0.02)), "--backend", "kinematic"]
    )
    assert ok.exit_code == 0, ok.output
    assert "Nod succeeded" in ok.output and "nod → done" in ok.output
    bad = runner.invoke(
        cli_app(), ["behave", str(write_behaviour(tmp_path, 1.0, 2.0)), "--backend", "kinematic"]
    )
    assert bad.exit_code == 1
    assert "Nod failed" in bad.output and "out of reach" in bad.output


def test_object_poses_come_from_the_declared_scene_without_a_simulator() -> None:
    stack: dict[str, Any] = {
        **PANDA_HAND_STACK,
        "scene": [{"name": "cube", "size": [0.1, 0.2, 0.3], "pose": [0.5, 0.0, 0.15]}],
    }
    robot = InProcessRobot(Session.build(problem_from_dict(stack)))
    assert robot.simulation is None
    np.testing.assert_allclose(robot.object_pose("cube").translation, [0.5, 0.0, 0.15])
    assert robot.object_size("cube") == (0.1, 0.2, 0.3)
    with pytest.raises(CartesioError, match="unknown scene object 'cub'"):
        robot.object_pose("cub")


def test_behave_realtime_runs_the_loop_at_wall_clock_rate_and_records_its_timing(
    tmp_path: Path,
) -> None:
    from cartesio_cli.record import topics
    from cartesio_cli.record.bag import Bag

    bag_path = tmp_path / "nod-rt"
    path = str(write_behaviour(tmp_path, 0.02))
    args = ["behave", path, "--backend", "kinematic", "--realtime", "--record", str(bag_path)]
    result = CliRunner().invoke(cli_app(), args)
    assert result.exit_code == 0, result.output
    assert "Nod succeeded" in result.output and "real time" in result.output
    output = " ".join(result.output.split())  # rich wraps long lines
    match = re.search(r"period ([\d.]+) ms \(nominal 4\.000\), jitter RMS ([\d.]+) ms", output)
    assert match, output
    with Bag(bag_path) as bag:
        timing = [m for _, _, m in bag.messages([topics.TIMING])]
        commands = [m for _, _, m in bag.messages([topics.COMMANDS])]
    periods = np.array([m.period for m in timing[1:]])
    # paced to the wall clock at the behaviour's 250 Hz (offline runs record periods of 0)
    assert len(timing) > 100 and abs(float(np.median(periods)) - 0.004) < 0.0005
    # the behaviour's calls reached the loop as recorded commands
    assert commands and {(m.source, m.method) for m in commands} == {("behaviour", "set_waypoints")}
    with pytest.raises(CartesioError, match="--video renders offline runs only"):
        behave(Path(path), backend="mujoco", realtime=True, video=tmp_path / "x.mp4")


def test_behave_realtime_publishes_the_task_links_a_behaviour_reads(tmp_path: Path) -> None:
    """Without a recorder too, the threaded loop's snapshots carry the tasks' link poses."""
    stack = Path(__file__).resolve().parents[1] / "stacks" / "panda.yaml"
    path = tmp_path / "look.py"
    path.write_text(
        textwrap.dedent(
            f"""
            from cartesio_cli.behave import Behaviour, BehaviourError, State, hold

            class Look(Behaviour):
                stack = "{stack}"
                rate = 250.0
                look = State(initial=True)
                done = State(final=True)
                failed = State(final=True)
                succeeded = look.to(done)
                aborted = failed.from_.any()

                def do_look(self, robot):
                    hold(robot, 0.1)
                    tcp = robot.frame_pose("panda_hand_tcp")  # a task link, base not world
                    if not 0.2 < tcp.translation[2] < 1.2:
                        raise BehaviourError(f"tcp at {{tcp.translation}}")
            """
        )
    )
    args = ["behave", str(path), "--backend", "kinematic", "--realtime", "--no-record"]
    result = CliRunner().invoke(cli_app(), args)
    assert result.exit_code == 0, result.output
    assert "Look succeeded" in result.output
