"""Recording: bag contents and readers, command replay (offline and threaded), diff, CLI."""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from cartesio_cli.record import attach_recorder, topics
from cartesio_cli.record.bag import Bag, is_finished, recording_metadata
from cartesio_cli.record.diff import diff_bags
from cartesio_cli.record.msgs import typestore
from cartesio_cli.record_commands import record_app
from cartesio_cli.replay import replay
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.session import Session

PANDA = ROOT / "stacks" / "panda.yaml"
POSE = {"position": [0.4, 0.1, 0.5], "quaternion": [1.0, 0.0, 0.0, 0.0]}


def _commands_at(schedule: dict[int, list[Command]]) -> Any:
    """An observer that queues commands after the given ticks (applied at the next one)."""

    def inject(loop: Any) -> None:
        for command in schedule.get(loop.ticks, []):
            loop.commands.submit(command)

    return inject


@pytest.fixture(scope="module")
def panda_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.6 s of the Panda demo with commands: a target, a failing one, a gain change."""
    path = tmp_path_factory.mktemp("rec") / "panda"
    session = Session.build(PANDA)
    session.observers.append(
        _commands_at(
            {
                100: [Command("set_pose_reference", "EndEffector", {"pose": POSE}, "test")],
                150: [Command("set_base_link", "EndEffector", {"base_link": "nowhere"}, "repl")],
                200: [
                    Command("set_lambda", "Postural", {"value": 0.05}, "ros"),
                    Command("set_weight", "Postural", {"weight": 0.5}, "ros"),
                ],
            }
        )
    )
    recorder = attach_recorder(session, path, flush_interval=0.1)
    recorder.record_transition(0.0, "pick", "idle", "reach", "start")
    session.run(0.6)
    assert recorder.stats is not None and recorder.stats.dropped == 0
    return path


def test_the_bag_reads_with_an_empty_typestore(panda_bag: Path) -> None:
    from rosbags.highlevel import AnyReader

    assert is_finished(panda_bag)
    with AnyReader([panda_bag]) as reader:  # no default typestore: types come from the bag
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        seen: dict[str, Any] = {}
        for conn, _, raw in reader.messages():
            if conn.topic not in seen:
                seen[conn.topic] = reader.deserialize(raw, conn.msgtype)
    assert counts[topics.JOINT_STATES] == 601 and counts[topics.STATE] == 601
    assert counts["/cartesian/EndEffector/state"] == 601
    assert counts["/cartesian/EndEffector/current_reference"] == 61  # 100 Hz
    assert counts[topics.TF] == 61 and counts[topics.COMMANDS] == 4
    assert counts[topics.TRANSITIONS] == 1 and counts[topics.METADATA] == 1
    joints = seen[topics.JOINT_STATES]
    assert joints.name[0] == "panda_joint1" and len(joints.position) == 7
    task = seen["/cartesian/EndEffector/state"]
    assert task.header.frame_id == "panda_link0" and task.distal_link == "panda_hand_tcp"
    assert task.base_link == "panda_link0" and task.type == "Cartesian"
    assert task.has_pose and task.control_mode == "position" and task.task_lambda == 0.05
    # The whole link tree, as robot_state_publisher would publish it: joints move on /tf,
    # fixed links (the hand, its tool frame) are latched once on /tf_static.
    moving = {(t.header.frame_id, t.child_frame_id) for t in seen[topics.TF].transforms}
    assert moving == {(f"ci/panda_link{i - 1}", f"ci/panda_link{i}") for i in range(1, 8)}
    assert counts[topics.TF_STATIC] == 1 and counts[topics.ROBOT_DESCRIPTION] == 1
    fixed = {t.child_frame_id for t in seen[topics.TF_STATIC].transforms}
    assert {"ci/panda_link0", "ci/panda_hand", "ci/panda_hand_tcp"} <= fixed
    assert ("ci/world", "ci/panda_link0") in {
        (t.header.frame_id, t.child_frame_id) for t in seen[topics.TF_STATIC].transforms
    }
    assert seen[topics.TRANSITIONS].target == "reach"
    meta = recording_metadata(panda_bag)
    assert meta["robot"]["repo_path"] == "robots/panda.yaml" and meta["rate"] == 1000.0
    assert meta["stack"]["text"] == PANDA.read_text() and meta["git"].get("revision")
    assert {"cartesio-cli", "rosbags", "pin"} <= set(meta["versions"])


def test_the_bag_reads_with_the_mcap_library(panda_bag: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with next(panda_bag.glob("*.mcap")).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        decoded = {}
        for _, channel, _, message in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, message)
    command = decoded[topics.COMMANDS]
    assert command.method == "set_pose_reference" and command.tick == 100
    # Foxglove shows the robot from /robot_description (links named like the TF frames,
    # meshes as the URDF writes them: nothing of this machine's paths) and the TF tree.
    schemas = {s.name for s in summary.schemas.values()}
    assert {
        "std_msgs/msg/String",
        "tf2_msgs/msg/TFMessage",
        "cartesio_msgs/msg/TaskState",
    } <= schemas
    urdf = decoded[topics.ROBOT_DESCRIPTION].data
    assert urdf.startswith("<robot") and '<link name="ci/panda_link0"' in urdf
    assert 'filename="package://example-robot-data/' in urdf and "file://" not in urdf
    assert str(ROOT) not in urdf and sys.prefix not in urdf
    assert command.source == "test" and command.error == ""
    assert len(decoded["/cartesian/Postural/state"].error) == 7


def test_commands_are_recorded_with_their_tick_and_error(panda_bag: Path) -> None:
    with Bag(panda_bag) as bag:
        commands = [m for _, _, m in bag.messages([topics.COMMANDS])]
    assert [(c.tick, c.method) for c in commands] == [
        (100, "set_pose_reference"),
        (150, "set_base_link"),
        (200, "set_lambda"),
        (200, "set_weight"),
    ]
    assert "unknown base link 'nowhere'" in commands[1].error
    assert Command.from_json(commands[0].json) == Command(
        "set_pose_reference", "EndEffector", {"pose": POSE}, "test"
    )


def test_replay_reproduces_the_run_exactly(panda_bag: Path, tmp_path: Path) -> None:
    result = replay(panda_bag, tmp_path / "replay")
    assert result.commands == 4 and result.ticks == 600
    report = diff_bags(panda_bag, result.path, tol=0.0)
    assert report.ok, [t for t in report.topics if not t.ok]
    assert {t.topic for t in report.topics} >= {topics.JOINT_STATES, topics.COMMANDS}
    assert all(t.max_abs == 0.0 for t in report.topics)
    assert recording_metadata(result.path)["replay_of"]["path"] == str(panda_bag.resolve())


def test_a_changed_gain_fails_the_diff_at_the_first_differing_time(
    panda_bag: Path, tmp_path: Path
) -> None:
    stack = tmp_path / "panda.yaml"
    stack.write_text(PANDA.read_text().replace("lambda: 0.05", "lambda: 0.06", 1))
    result = replay(panda_bag, tmp_path / "changed", stack=stack)
    report = diff_bags(panda_bag, result.path, tol=1e-9)
    assert not report.ok and "stack.text" in report.metadata_changes
    failed = {t.topic: t for t in report.failures}
    assert "/cartesian/EndEffector/state" in failed and topics.JOINT_STATES in failed
    # The target starts at t=0: the motion differs within the first ticks.
    first = failed[topics.JOINT_STATES].first_time
    assert first is not None and 0.0 < first <= 0.01
    assert failed["/cartesian/EndEffector/state"].first_field.startswith(("task_lambda", "error"))

    runner = CliRunner(env={"COLUMNS": "200"})
    done = runner.invoke(record_app, ["diff", str(panda_bag), str(result.path), "--tol", "1e-9"])
    assert done.exit_code == 1, done.output
    assert "/joint_states" in done.output and re.search(r"t=0\.00\d s", done.output)
    assert "first: /cartesian/EndEffector/state from t=0.000 s (task_lambda)" in done.output
    same = runner.invoke(record_app, ["diff", str(panda_bag), str(panda_bag)])
    assert same.exit_code == 0 and "agree within tolerance" in same.output
    loose = runner.invoke(
        record_app,
        ["diff", str(panda_bag), str(result.path), "--tol", "10", "--ignore", "/cartesian/*"],
    )
    assert loose.exit_code == 0, loose.output
    assert "EndEffector" not in loose.output


def test_a_threaded_run_with_client_commands_replays_exactly(tmp_path: Path) -> None:
    session = Session.build(PANDA)
    runner = RealtimeRunner(session.loop)
    recorder = attach_recorder(session, tmp_path / "live", runner=runner)
    runner.start()
    client = CartesianClient(LocalTransport(runner, source="api"))
    hand = client.get_task("EndEffector")
    start = hand.get_current_pose()
    start.translation = start.translation + np.array([0.0, 0.05, 0.05])
    time.sleep(0.05)
    hand.set_pose_reference(start)
    client.get_task("Postural").set_lambda(0.02)
    time.sleep(0.2)
    runner.stop()
    stats = recorder.close()
    assert runner.error is None and stats is not None
    assert stats.dropped == 0 and runner.dropped == 0
    assert stats.rows == runner.loop.ticks + 1  # every tick, plus the initial state
    result = replay(tmp_path / "live", tmp_path / "again")
    assert result.commands == 2
    report = diff_bags(tmp_path / "live", result.path, tol=1e-9)
    assert report.ok, [t for t in report.topics if not t.ok]


def test_sqlite3_storage(tmp_path: Path) -> None:
    session = Session.build(PANDA)
    attach_recorder(session, tmp_path / "db", storage="sqlite3")
    session.run(0.1)
    assert next((tmp_path / "db").glob("*.db3")).exists() and is_finished(tmp_path / "db")
    with Bag(tmp_path / "db") as bag:
        assert bag.topics[topics.JOINT_STATES][1] == 101


def test_templates_serialize_like_rosbags(panda_bag: Path) -> None:
    store = typestore()
    with Bag(panda_bag) as bag:
        for topic, (msgtype, count) in bag.topics.items():
            if not count:
                continue
            _, _, raw = next(bag.raw([topic]))
            message = bag.deserialize(topic, raw)
            assert store.serialize_cdr(message, msgtype) == raw, topic


def test_plot_and_info(panda_bag: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    done = runner.invoke(record_app, ["plot", str(panda_bag), "-o", str(tmp_path / "plots")])
    assert done.exit_code == 0, done.output
    names = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert names == ["joints.png", "references.png", "task_errors.png", "timing.png"]
    assert all((tmp_path / "plots" / n).stat().st_size > 10_000 for n in names)
    info = runner.invoke(record_app, ["info", str(panda_bag)], env={"COLUMNS": "200"})
    assert info.exit_code == 0, info.output
    assert "duration 0.600 s" in info.output and "/joint_states" in info.output
    assert re.search(r"/cartesian/EndEffector/state .*TaskState .* 601 ", info.output)


def _core_recording(folder: Path, backend: str, copy_rows: bool) -> tuple[Path, int]:
    """A Panda moving for 0.3 s, ticked through a control core (as its process does, without
    the pacing) and recorded; ``copy_rows=False`` makes the recorder encode its own rows.
    The bag, and how many ticks had the core's row copied."""
    from cartesio_cli.control_process.core import ControlCore
    from cartesio_cli.record.recorder import BagRecording
    from cartesio_cli.runtime.commands import pose_to_dict
    from cartesio_cli.runtime.snapshot import task_frames

    session = Session.build(ROOT / "stacks" / "panda.yaml", backend=backend)
    loop = session.loop
    core = ControlCore(
        session, f"rows-{folder.name}-{backend}-{copy_rows}", frames=task_frames(loop)
    )
    recording = session.attach(BagRecording(folder, runner=core, realtime=False))
    recorder = recording.recorder
    assert recorder is not None and recorder._published is core
    if not copy_rows:
        recorder._published = None
    copied = []
    original = recorder._copies

    def counted(published: Any) -> bool:
        copied.append(original(published))
        return copied[-1]

    recorder._copies = counted  # type: ignore[method-assign]
    hand = loop.controller.get_task("EndEffector")
    target = hand.get_current_pose()
    target.translation[2] -= 0.05
    loop.commands.submit(
        Command("set_pose_reference", "EndEffector", {"pose": pose_to_dict(target)})
    )
    for tick in range(300):
        loop.tick()
        core._publish(float(tick))  # a fixed wall stamp: the bags can be equal
    session.close()
    core.close()
    return folder, sum(copied)


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_a_control_process_recording_copies_the_published_rows_to_the_bit(
    backend: str, tmp_path: Path
) -> None:
    """The row the loop publishes for its clients is the bag's (the recorder adds only the
    simulation block): the same run recorded both ways gives the same bag, every number."""
    copied, n = _core_recording(tmp_path / "copied", backend, copy_rows=True)
    encoded, none = _core_recording(tmp_path / "encoded", backend, copy_rows=False)
    assert n == 300 and none == 0
    report = diff_bags(encoded, copied, tol=0.0)
    assert report.ok, [t for t in report.topics if not t.ok]
    assert {t.topic for t in report.topics} >= {topics.JOINT_STATES, "/cartesian/EndEffector/state"}
    assert all(t.max_abs == 0.0 for t in report.topics)
