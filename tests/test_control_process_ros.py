"""The ROS 2 bridge is a client of the control process like any other: killing it (``kill -9``)
neither stops nor slows the loop, and a bridge started again serves the same running loop.
Three processes: the control process, the bridge, and this one (the ROS 2 client)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import yaml
from ros_harness import PANDA_STACK, connected, home, ros_server, use_ros_env, wait_for

from cartesio_cli.errors import CartesioError
from cartesio_cli.realtime.launch import CoreOptions, CoreProcess
from cartesio_cli.realtime.remote import CoreClient

DOMAIN_ID = 1 + (os.getpid() + 37) % 100
LEASE = 40.0  # s: how long DDS may keep a dead participant's endpoints matched


@contextmanager
def bridge(folder: Path, core: str) -> Iterator[subprocess.Popen[str]]:
    """``python -m cartesio_cli.ros.server --attach CORE``, until it says it serves."""
    with ros_server(folder, DOMAIN_ID, "--attach", core) as (process, lines):
        assert f"control process {core}" in "".join(lines)
        yield process


def _rate(observer: CoreClient, seconds: float) -> float:
    first, start = observer.status("ticks"), time.monotonic()
    time.sleep(seconds)
    return (observer.status("ticks") - first) / (time.monotonic() - start)


def _move(client: object, dz: float) -> np.ndarray:
    hand = home(client)  # type: ignore[arg-type]
    pose = hand.get_current_pose()
    pose.translation = pose.translation + np.array([0.0, 0.0, dz])
    hand.set_pose_reference(pose)
    assert hand.wait_reach(10.0)
    return np.asarray(pose.translation)


def test_a_killed_bridge_leaves_the_loop_running_and_a_new_one_serves_it(tmp_path: Path) -> None:
    use_ros_env(tmp_path, DOMAIN_ID)
    stack = tmp_path / "stack.yaml"
    stack.write_text(yaml.safe_dump(PANDA_STACK))
    core = CoreProcess(CoreOptions(stack, name=f"bridge-test-{os.getpid()}")).start()
    try:
        with CoreClient(core.name, "observer") as observer:
            with bridge(tmp_path, core.name) as first, connected(DOMAIN_ID) as client:
                target = _move(client, -0.03)
                before = _rate(observer, 1.0)
                first.send_signal(signal.SIGKILL)
                first.wait(10)
                during = _rate(observer, 1.0)
                assert during > 0.9 * before, f"{during:.0f} ticks/s after the kill ({before:.0f})"
                assert wait_for(lambda: observer.status("clients") == 1, 5.0)  # it let go
                hand_now = observer.latest.tasks["Hand"].pose.translation
                np.testing.assert_allclose(hand_now, target, atol=1e-3)  # it held its reference
                with bridge(tmp_path, core.name):
                    # The same client, the same running loop, through the new bridge: DDS
                    # answers this client's calls again once it drops the dead bridge's
                    # participant (its lease, ~10 s with Fast DDS's defaults).
                    deadline = time.monotonic() + LEASE
                    while True:
                        try:
                            moved = _move(client, 0.03)
                            break
                        except CartesioError:
                            assert time.monotonic() < deadline, "the new bridge never answered"
            assert observer.latest.tick > 3000
            np.testing.assert_allclose(moved, target + [0.0, 0.0, 0.03], atol=1e-9)
    finally:
        assert core.stop() == 0
