"""The ``cartesio`` command on the shipped stacks and on a bare URDF/SRDF (Talos)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

TALOS = "package://example-robot-data/robots/talos_data"
TALOS_STACK = """\
stack:
  - [LeftSole, RightSole]
  - [LeftHand, RightHand, Com]
  - [Postural]
constraints: [JointLimits, VelocityLimits]
LeftSole: {type: Cartesian, distal_link: left_sole_link}
RightSole: {type: Cartesian, distal_link: right_sole_link}
LeftHand: {type: Cartesian, distal_link: gripper_left_base_link, lambda: 0.05}
RightHand: {type: Cartesian, distal_link: gripper_right_base_link, lambda: 0.05}
Com: {type: Com, indices: [0, 1], lambda: 0.05}
Postural: {type: Postural, lambda: 0.01}
JointLimits: {type: JointLimits}
VelocityLimits: {type: VelocityLimits}
targets:
  LeftHand: {position_offset: [0.1, 0.0, 0.1], time: 0.5}
"""


def cartesio(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "160"}
    return subprocess.run(
        [sys.executable, "-m", "cartesio_cli.cli", *args],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=300,
    )  # fmt: skip


@pytest.mark.parametrize("name", ["centauro", "g1", "panda"])
def test_check_and_run_every_shipped_stack(name: str) -> None:
    checked = cartesio("check", f"stacks/{name}.yaml")
    assert checked.returncode == 0, checked.stderr
    assert "level 0" in checked.stdout and "stack is valid" in checked.stdout
    done = cartesio("run", f"stacks/{name}.yaml", "--duration", "0.5", "--no-record")
    assert done.returncode == 0, done.stderr
    assert "every tick solved" in done.stdout
    assert re.search(r"500 │ +\d+ µs", done.stdout), done.stdout
    assert done.stdout.count("0 violations") == 2


def test_run_a_bare_urdf_and_srdf(tmp_path: Path) -> None:
    stack = tmp_path / "talos.yaml"
    stack.write_text(TALOS_STACK)
    done = cartesio(
        "run", str(stack), "--duration", "0.6", "--record", str(tmp_path / "bag"),
        "--urdf", f"{TALOS}/robots/talos_reduced.urdf", "--srdf", f"{TALOS}/srdf/talos.srdf",
        "--floating-base", "--home", "half_sitting",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "floating base" in done.stdout and "every tick solved" in done.stdout
    info = cartesio("info", str(tmp_path / "bag"))  # recorded by default, readable
    assert info.returncode == 0 and "/joint_states" in info.stdout, info.stderr
    row = next(line for line in done.stdout.splitlines() if "LeftHand" in line and "mm" in line)
    assert float(row.split("│")[4].split()[0]) < 1.0  # reached within a millimetre


def test_missing_robot_is_a_clear_error(tmp_path: Path) -> None:
    stack = tmp_path / "talos.yaml"
    stack.write_text(TALOS_STACK)
    done = cartesio("check", str(stack))
    assert done.returncode == 2 and "no robot given" in done.stderr
    assert "Traceback" not in done.stderr


def test_run_realtime_is_paced_to_the_wall_clock_and_reports_its_jitter() -> None:
    done = cartesio(
        "run", "stacks/panda.yaml", "--duration", "0.5", "--rate", "250", "--realtime",
        "--no-record",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    output = " ".join(done.stdout.split())
    match = re.search(
        r"wall clock: period ([\d.]+) ms \(nominal 4\.000\), jitter RMS [\d.]+ ms, p99 [\d.]+ ms; "
        r"\d+ of (\d+) ticks longer than the period",
        output,
    )
    assert match, output
    # 125 ticks, paced without drift: the periods average to the nominal one
    assert int(match[2]) == 124 and abs(float(match[1]) - 4.0) < 0.2
