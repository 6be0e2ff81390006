"""The distribution ``cartesio-cli`` builds a wheel from the checkout's files, and the installed
wheel runs on its own: its robots, stacks, behaviours and message definitions travel with it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from conftest import ROOT


def _checkout_copy(target: Path) -> Path:
    """The files git knows (tracked, or new and not ignored): what a clean clone holds."""
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for name in listed:
        source = ROOT / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


def test_the_wheel_carries_what_it_needs_and_runs_alone(tmp_path: Path) -> None:
    source = _checkout_copy(tmp_path / "clone")
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         str(source), "-w", str(tmp_path / "dist")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("cartesio_cli-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
        assert "Name: cartesio-cli" in archive.read(metadata).decode()
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        points = archive.read(entry_points).decode()
    assert "cartesio = cartesio_cli.cli:main" in points and "ik = " in points
    for shipped in (
        "robots/panda.yaml", "robots/g1.srdf", "stacks/centauro.yaml",
        "behaviors/pick_box.py", "interfaces/cartesio_msgs/msg/TaskState.msg",
    ):  # fmt: skip
        assert f"cartesio_cli/share/{shipped}" in names, shipped

    site = tmp_path / "site"
    installed = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
         str(wheel)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert installed.returncode == 0, installed.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = subprocess.run(
        [sys.executable, "-c",
         "import cartesio_cli, cartesio_cli.shipped as s, cartesio_cli.record.msgs as m; "
         "print(cartesio_cli.__file__); print(s.shipped_root()); print(sorted(m.DEFINITIONS))"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert probe.returncode == 0, probe.stderr[-2000:]
    module, root, definitions = probe.stdout.splitlines()
    assert module.startswith(str(site)) and root == str(site / "cartesio_cli" / "share")
    assert "TaskState" in definitions
    check = subprocess.run(
        [sys.executable, "-m", "cartesio_cli.cli", "check", "panda"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert check.returncode == 0, check.stderr[-2000:]
    assert "stack is valid" in check.stdout
