"""Recording on MuJoCo: ground truth topics (measured joints, object poses, contacts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

pytest.importorskip("mujoco")

from cartesio_cli.record import attach_recorder, topics  # noqa: E402
from cartesio_cli.record.bag import Bag  # noqa: E402
from cartesio_cli.record.diff import diff_bags  # noqa: E402
from cartesio_cli.replay import replay  # noqa: E402
from cartesio_cli.session import Session  # noqa: E402


def _panda_with_a_box(tmp_path: Path) -> Path:
    robot = (ROOT / "robots" / "panda.yaml").read_text()
    (tmp_path / "panda_box.yaml").write_text(
        robot + "scene:\n  - {name: box, size: [0.1, 0.1, 0.1], pose: [0.5, 0.0, 0.05]}\n"
    )
    stack = (ROOT / "stacks" / "panda.yaml").read_text()
    stack = stack.replace("robot: ../robots/panda.yaml", "robot: panda_box.yaml")
    path = tmp_path / "stack.yaml"
    path.write_text(stack)
    return path


def test_mujoco_ground_truth_is_recorded_and_replays(tmp_path: Path) -> None:
    session = Session.build(_panda_with_a_box(tmp_path), backend="mujoco")
    recorder = attach_recorder(session, tmp_path / "sim")
    session.run(0.3)
    assert recorder.stats is not None and recorder.stats.dropped == 0
    with Bag(tmp_path / "sim") as bag:
        assert bag.topics[topics.SIM_JOINT_STATES][1] == 301
        objects = [m for _, _, m in bag.messages([topics.SIM_OBJECTS])]
        contacts = [m for _, _, m in bag.messages([topics.SIM_CONTACTS])]
    box = objects[-1].transforms[0]
    assert box.child_frame_id == "box" and abs(box.transform.translation.z - 0.05) < 3e-3
    last = contacts[-1]
    pairs = list(zip(last.body1, last.body2, strict=True))
    force = last.force[pairs.index(("world", "box"))]
    assert force.z > 0.5  # the floor carries the box
    result = replay(tmp_path / "sim", tmp_path / "again")
    report = diff_bags(tmp_path / "sim", result.path, tol=1e-9)
    assert report.ok, [(t.topic, t.first_time, t.max_abs) for t in report.failures]
    assert np.isfinite([t.max_abs for t in report.topics]).all()
