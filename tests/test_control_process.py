"""The control process: its loop serves clients in other processes over shared memory, and
no client — malformed, flooding or killed — stops it or slows it; its end is noticed at once
and leaves nothing in /dev/shm."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PANDA_HAND_STACK

from cartesio_cli.errors import CartesioError
from cartesio_cli.realtime.launch import CoreOptions, CoreProcess
from cartesio_cli.realtime.remote import CoreClient
from cartesio_cli.runtime.commands import Command, pose_to_dict

ROOT = Path(__file__).resolve().parents[1]


def _shm() -> set[str]:
    return set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()


@pytest.fixture
def core(tmp_path: Path) -> Iterator[CoreProcess]:
    stack = tmp_path / "stack.yaml"
    stack.write_text(yaml.safe_dump(PANDA_HAND_STACK))
    process = CoreProcess(CoreOptions(stack, name=f"test-{os.getpid()}-{tmp_path.name}")).start()
    yield process
    process.stop()


def _ticks_per_second(client: CoreClient, seconds: float) -> float:
    first, start = client.status("ticks"), time.monotonic()
    time.sleep(seconds)
    return (client.status("ticks") - first) / (time.monotonic() - start)


def test_commands_from_two_clients_are_applied_and_answered_to_their_sender(
    core: CoreProcess,
) -> None:
    with CoreClient(core.name, "one") as one, CoreClient(core.name, "two") as two:
        assert one.pid == two.pid == core.pid
        assert list(one.latest.tasks) == ["Hand", "Postural"]
        one.submit(Command("set_lambda", "Hand", {"value": 0.35})).result(2.0)
        with pytest.raises(CartesioError, match="unknown base link 'nowhere'"):
            two.submit(Command("set_base_link", "Hand", {"base_link": "nowhere"})).result(2.0)
        tick = one.latest.tick
        for client in (one, two):  # both see the applied change in the next snapshots
            snapshot = client.wait_for_tick(tick + 2, 2.0)
            assert snapshot is not None and snapshot.tasks["Hand"].lambda_ == pytest.approx(0.35)
        # A malformed command is refused where it is made: it never reaches the loop.
        with pytest.raises(CartesioError, match="unknown task command"):
            one.submit(Command("explode", "Hand"))


def test_a_pose_reference_is_reached_and_malformed_bytes_are_refused(core: CoreProcess) -> None:
    with CoreClient(core.name, "test") as client:
        hand = client.latest.tasks["Hand"]
        target = hand.pose.copy()
        target.translation[2] -= 0.05
        position = target.translation.tolist()
        pose = {"position": position, "quaternion": [0.0, 0.0, 0.0, 1.0]}
        pose["quaternion"] = list(map(float, _quaternion(hand.pose.rotation)))
        client.submit(Command("set_pose_reference", "Hand", {"pose": pose})).result(2.0)
        # Raw garbage straight into the shared queue: the loop refuses it and goes on.
        garbage_list = (
            b"{",
            b"[1, 2]",
            b'{"method": 3}',
            b"\xff\xfe",
            b'{"method":"abort"}',
            b'{"method": ["set_pose_reference"], "task": {"a": 1}}',
            b'{"method": "set_velocity_reference", "task": ["Hand"], "args": []}',
        )
        for garbage in garbage_list:
            assert client._queue.put(garbage)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            snapshot = client.wait_for_tick(client.latest.tick + 1, 1.0)
            assert snapshot is not None
            if np.linalg.norm(snapshot.tasks["Hand"].pose.translation - target.translation) < 1e-3:
                break
        else:
            pytest.fail("the Hand never reached its reference")
        assert client.status("rejected") >= len(garbage_list)
        assert client.running


def _quaternion(rotation: np.ndarray) -> list[float]:
    import pinocchio as pin

    q = pin.Quaternion(rotation)
    return [q.x, q.y, q.z, q.w]


STREAMER = textwrap.dedent(
    """
    import sys, time
    from cartesio_cli.realtime.remote import CoreClient
    from cartesio_cli.runtime.commands import Command
    client = CoreClient(sys.argv[1], "teleop")
    client.submit(Command("set_control_mode", "Hand", {"mode": "velocity"})).result(5)
    print("streaming", flush=True)
    while True:  # a teleoperation stream at 5 kHz, until killed
        client.submit(Command("set_velocity_reference", "Hand", {"twist": [0, 0, 0.02, 0, 0, 0]}))
        time.sleep(0.0002)
    """
)


def test_each_tick_s_solution_reaches_the_sinks_and_snapshots_only_the_ticks_wanted(
    core: CoreProcess,
) -> None:
    with CoreClient(core.name, "observer") as client:
        solutions: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        sink = lambda tick, q, v: solutions.__setitem__(tick, (q.copy(), v.copy()))  # noqa: E731
        client.add_solution_sink(sink)
        every_tenth = client.subscribe(wants=lambda tick: tick % 10 == 0)
        target = client.latest.tasks["Hand"].pose.copy()
        target.translation[2] -= 0.05  # a motion: the solutions differ tick to tick
        client.submit(Command("set_pose_reference", "Hand", {"pose": pose_to_dict(target)}))
        time.sleep(0.5)
        client.remove_solution_sink(sink)
        client.unsubscribe(every_tenth)
        snapshots = []
        while not every_tenth.empty():
            snapshots.append(every_tenth.get_nowait())
    assert len(snapshots) >= 20 and all(s.tick % 10 == 0 for s in snapshots)
    moving = [s for s in snapshots if np.abs(s.v).max() > 1e-3]
    assert moving, "the arm never moved"
    for snapshot in snapshots:  # a sink's solution is its tick's row, to the bit
        q, v = solutions[snapshot.tick]
        assert np.array_equal(q, snapshot.q) and np.array_equal(v, snapshot.v)
    ticks = sorted(solutions)
    assert len(ticks) > 0.9 * (ticks[-1] - ticks[0] + 1)  # (almost) every tick, not a sample


def test_a_raising_sink_is_counted_and_a_stalled_reader_sends_only_the_newest_solutions(
    core: CoreProcess,
) -> None:
    with CoreClient(core.name, "observer") as client:
        ticks: list[int] = []
        stalled = []

        def broken(tick: int, q: np.ndarray, v: np.ndarray) -> None:
            raise ValueError("a sink bug")

        def slow_once(tick: int, q: np.ndarray, v: np.ndarray) -> None:
            if not stalled:
                stalled.append(tick)
                time.sleep(0.3)  # ~300 rows pile up behind the reader

        for sink in (broken, slow_once, lambda tick, q, v: ticks.append(tick)):
            client.add_solution_sink(sink)
        time.sleep(0.8)
        assert client.running and client.callback_errors > 100
        assert client.last_callback_error == "ValueError: a sink bug"
        client.submit(Command("set_lambda", "Hand", {"value": 0.3})).result(2.0)  # still served
    assert len(set(ticks)) == len(ticks)  # no solution twice
    skipped = int(np.diff(ticks).max())
    assert 200 < skipped < 320, skipped  # the backlog's older solutions were left out...
    after = ticks[ticks.index(stalled[0]) + 1 :]
    assert after[0] - stalled[0] == skipped and len(after) > 100  # ...right after the stall


def test_a_killed_client_neither_stops_nor_slows_the_loop_and_its_stream_expires(
    core: CoreProcess,
) -> None:
    with CoreClient(core.name, "observer") as observer:
        before = _ticks_per_second(observer, 1.0)
        streamer = subprocess.Popen(
            [sys.executable, "-c", STREAMER, core.name], stdout=subprocess.PIPE, text=True
        )
        try:
            assert streamer.stdout is not None and streamer.stdout.readline() == "streaming\n"
            time.sleep(0.5)
            assert np.abs(observer.latest.v).max() > 1e-4  # the stream moves the arm
            streamer.send_signal(signal.SIGKILL)
            streamer.wait()
            killed_at = observer.latest.tick
            after = _ticks_per_second(observer, 1.0)
        finally:
            if streamer.poll() is None:
                streamer.kill()
        assert after > 0.9 * before, f"{after:.0f} ticks/s after the kill, {before:.0f} before"
        # The dead client's velocity reference expired by its TTL: the arm is at rest.
        snapshot = observer.wait_for_tick(killed_at + 1000, 5.0)
        assert snapshot is not None and np.abs(snapshot.v).max() < 1e-6
        assert observer.status("clients") == 1  # the loop let the dead one go


def test_the_end_of_the_loop_is_noticed_within_100_ms_and_leaves_no_shared_memory(
    tmp_path: Path,
) -> None:
    stack = tmp_path / "stack.yaml"
    stack.write_text(yaml.safe_dump(PANDA_HAND_STACK))
    before = _shm()
    core = CoreProcess(CoreOptions(stack, name=f"kill-{os.getpid()}")).start()
    try:
        client = CoreClient(core.name, "test")
        client.submit(Command("set_lambda", "Hand", {"value": 0.3})).result(2.0)
        os.kill(core.pid, signal.SIGKILL)
        killed = time.monotonic()
        while client.running and time.monotonic() - killed < 1.0:
            time.sleep(0.001)
        noticed = time.monotonic() - killed
        assert not client.running and noticed < 0.1, f"noticed after {noticed * 1e3:.0f} ms"
        with pytest.raises(CartesioError, match="stopped"):
            client.submit(Command("set_lambda", "Hand", {"value": 0.3}))
        client.close()
    finally:
        core.stop()
    assert _shm() == before
    with pytest.raises(CartesioError, match="no control process named"):
        CoreClient(core.name, "late")


def test_a_clean_stop_reports_its_timing_and_a_name_is_taken_once(
    core: CoreProcess, tmp_path: Path
) -> None:
    stack = tmp_path / "stack.yaml"
    with pytest.raises(CartesioError, match="already running"):
        CoreProcess(CoreOptions(stack, name=core.name)).start()
    with CoreClient(core.name, "test") as client:
        assert client.wait_for_tick(client.latest.tick + 100, 2.0) is not None
        assert core.stop() == 0
        deadline = time.monotonic() + 1.0
        while client.running and time.monotonic() < deadline:
            time.sleep(0.001)
        assert not client.running
    assert core.timing is not None and core.timing["ticks"] > 100


def test_a_recording_control_process_survives_its_killed_writer(tmp_path: Path) -> None:
    stack = tmp_path / "stack.yaml"
    stack.write_text(yaml.safe_dump(PANDA_HAND_STACK))
    bag = tmp_path / "bag"
    options = CoreOptions(stack, name=f"rec-{os.getpid()}", record=bag)
    core = CoreProcess(options).start()
    try:
        with CoreClient(core.name, "test") as client:
            time.sleep(0.5)
            children = Path(f"/proc/{core.pid}/task/{core.pid}/children").read_text().split()
            assert children, "the recorder's writer process is missing"
            before = _ticks_per_second(client, 0.5)
            for pid in children:
                os.kill(int(pid), signal.SIGKILL)
            after = _ticks_per_second(client, 1.0)
            assert after > 0.9 * before
            client.submit(Command("set_lambda", "Hand", {"value": 0.3})).result(2.0)
    finally:
        assert core.stop() == 0
    assert (bag / "metadata.yaml").exists() or any(bag.iterdir())
    assert json.dumps(core.timing)


def test_a_client_cannot_shrink_shared_memory_under_the_loop(core: CoreProcess) -> None:
    """A segment that could be shrunk would kill the loop with SIGBUS when it next reads it:
    every segment's size is sealed, and the loop refuses a queue that is not."""
    import socket

    from cartesio_cli.memfd import Segment
    from cartesio_cli.realtime import protocol

    with CoreClient(core.name, "observer") as observer:
        with pytest.raises(PermissionError):  # our own segments: sealed
            os.ftruncate(observer._queue.fd, 16)
        unsealed = os.memfd_create("unsealed", os.MFD_CLOEXEC)
        os.ftruncate(unsealed, 1 << 16)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        sock.settimeout(5.0)
        sock.connect(protocol.address(core.name))
        protocol.send(sock, {"source": "evil"}, (unsealed,))
        assert sock.recv(1 << 16) == b""  # refused: the connection is closed, no welcome
        sock.close()
        os.close(unsealed)
        with pytest.raises(ValueError, match="sealed"):
            fd = os.memfd_create("plain", os.MFD_CLOEXEC)
            os.ftruncate(fd, 64)
            Segment.from_fd(fd)
        assert _ticks_per_second(observer, 0.5) > 500 and observer.running
