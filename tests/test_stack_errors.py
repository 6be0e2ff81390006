"""Malformed stacks give one clear message naming the file, task and key; no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.robot import RobotConfig, RobotModel
from cartesio_cli.stack import load_problem

GOOD = """\
robot: ROBOT_FILE
stack:
  - [Reach]
  - [Postural]
constraints: [JointLimits]
Reach:
  type: Cartesian
  distal_link: panda_hand_tcp
  lambda: 0.1
Postural:
  type: Postural
JointLimits:
  type: JointLimits
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "stack.yaml"
    path.write_text(text.replace("ROBOT_FILE", str(ROOT / "robots" / "panda.yaml")))
    return path


def _build(path: Path) -> IkController:
    problem = load_problem(path)
    assert problem.robot is not None
    return IkController(RobotModel(RobotConfig.load(problem.robot)), problem)


CASES = [
    # (replace this, with that, expected words in the message)
    ("  - [Postural]\n", "  - [Postural\n", ["YAML syntax error", "stack.yaml:"]),
    ("type: Cartesian", "type: Cartesain", ["task 'Reach'", "key 'type'", "'Cartesian'"]),
    ("panda_hand_tcp", "panda_hand_tpc", ["task 'Reach'", "key 'distal_link'", "'panda_hand_tcp'"]),
    ("lambda: 0.1", "lambda: fast", ["task 'Reach'", "key 'lambda'", "finite number"]),
    ("lambda: 0.1", "lambda: 0.1\n  indices: [0, 7]", ["key 'indices'", "index 7 out of range"]),
    ("lambda: 0.1", "lambda: 0.1\n  indices: [a]", ["key 'indices'", "list of integers"]),
    ("lambda: 0.1", "lambda: 0.1\n  distal_lnk: x", ["key 'distal_lnk'", "'distal_link'"]),
    ("  - [Postural]", "  - [Posturl]", ["key 'stack'", "'Posturl' is not defined", "'Postural'"]),
    ("  type: Postural", "  type: Postural\n  disabled_joints: [panda_joint9]", ["panda_joint9"]),
    (
        "  type: JointLimits",
        "  type: JointLimits\n  limits: {panda_joint1: [1, -1]}",
        ["min <= max"],
    ),
    ("  type: Postural", "  type: Postural\n  weight: [1, 2]", ["key 'weight'", "2 entries"]),
]


@pytest.mark.parametrize(("old", "new", "words"), CASES)
def test_malformed_stack_names_the_culprit(
    tmp_path: Path, old: str, new: str, words: list[str]
) -> None:
    text = GOOD.replace(old, new, 1)
    assert text != GOOD
    path = _write(tmp_path, text)
    with pytest.raises(CartesioError) as info:
        _build(path)
    message = info.value.format()
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_the_good_stack_builds(tmp_path: Path) -> None:
    assert _build(_write(tmp_path, GOOD)).levels


def test_error_lines_point_at_the_key(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD.replace("panda_hand_tcp", "nowhere"))
    with pytest.raises(CartesioError) as info:
        _build(path)
    assert info.value.line == 8  # the distal_link line


def test_foreign_keys_and_solver_options_warn_instead_of_failing(tmp_path: Path) -> None:
    text = GOOD.replace("lambda: 0.1", "lambda: 0.1\n  use_inertia: true") + (
        "solver_options:\n  back_end: qpoases\n  front_end: nhqp\n  regularization: 1e-5\n"
    )
    problem = load_problem(_write(tmp_path, text))
    joined = "\n".join(problem.warnings)
    assert "use_inertia" in joined and "qpoases" in joined and "nhqp" in joined
    assert problem.solver_options.regularization == 1e-5
    assert problem.solver_options.back_end == "piqp"


def test_cli_prints_one_line_and_no_traceback(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD.replace("type: Cartesian", "type: Cartesain"))
    env = {**os.environ, "COLUMNS": "200"}
    done = subprocess.run(
        [sys.executable, "-m", "cartesio_cli.cli", "check", str(path)],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert "Traceback" not in done.stderr + done.stdout
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "unknown task type 'Cartesain'" in lines[0], done.stderr
