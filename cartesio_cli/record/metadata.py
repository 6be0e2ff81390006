"""What a recording says about its run: files, settings, versions, git revision.

Stored as JSON in the bag (the first message of ``/cartesio/metadata`` and the
``cartesio.metadata`` entry of ``metadata.yaml``'s ``custom_data``) so that replay can
rebuild the same controller from the bag alone.

What defines the run is machine-independent: file texts and digests, files inside this
checkout by their repository path, URDF/SRDF by the URI the robot file gives, settings,
joints and limits. What is machine- or run-specific by design is kept apart and never
compared by ``cartesio diff``: ``created``, ``command_line``, ``host`` (CPU, BLAS kernel),
``versions``, ``git`` and the absolute ``path`` of files outside the checkout.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import platform
import subprocess
import sys
from importlib import metadata as _pkg
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "cartesio-recording"
FORMAT_VERSION = 1
PACKAGES = (
    "cartesio-cli", "pin", "piqp", "daqp", "numpy", "scipy", "ruckig", "mujoco", "rosbags",
    "example-robot-data",
)  # fmt: skip


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on (those present)."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = _pkg.version(name)
        except _pkg.PackageNotFoundError:
            continue
    return versions


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        done = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=5, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def project_root() -> Path:
    """The checkout this package runs from (its parent folder)."""
    return Path(__file__).resolve().parents[2]


def git_info(where: Path | None = None) -> dict[str, Any]:
    """Revision and dirtiness of the git checkout holding ``where`` (the package by default)."""
    cwd = where or project_root()
    revision = _git(["rev-parse", "HEAD"], cwd)
    if revision is None:
        return {}
    status = _git(["status", "--porcelain", "--untracked-files=no"], cwd)
    return {"revision": revision, "dirty": bool(status)}


def _file_entry(path: Path | None) -> dict[str, Any]:
    if path is None:
        return {}
    path = Path(path).resolve()
    entry: dict[str, Any] = {}
    if path.is_relative_to(project_root()):
        entry["repo_path"] = str(path.relative_to(project_root()))
    else:
        entry["path"] = str(path)  # machine-specific: only for files outside the checkout
    if path.is_file():
        data = path.read_bytes()
        entry["sha256"] = hashlib.sha256(data).hexdigest()
        with contextlib.suppress(UnicodeDecodeError):
            entry["text"] = data.decode("utf8")
    return entry


def _digest(path: Path | None, uri: str = "") -> dict[str, Any]:
    entry = _file_entry(path)
    entry.pop("text", None)
    if uri.startswith("package://"):
        entry["uri"] = uri  # resolves on any machine with the same robot data
        entry.pop("path", None)
    return entry


def host_info() -> dict[str, Any]:
    """The machine a run was recorded on (its BLAS kernel decides the last bits)."""
    info: dict[str, Any] = {"machine": platform.machine(), "system": platform.system()}
    try:
        from threadpoolctl import threadpool_info

        kernels = sorted(
            {str(i.get("architecture")) for i in threadpool_info() if "architecture" in i}
        )
        info["blas_kernels"] = kernels
    except Exception:  # informational only
        pass
    return info


def _finite(values: np.ndarray) -> list[float | None]:
    return [float(x) if np.isfinite(x) else None for x in values]


def collect_metadata(session: Any, stack_text: str | None = None) -> dict[str, Any]:
    """The metadata of a run of ``session`` (a :class:`~cartesio_cli.session.Session`)."""
    robot = session.robot
    config = robot.config
    loop = session.loop
    problem = session.problem
    stack = _file_entry(problem.source)
    if stack_text is not None:
        stack["text"] = stack_text
    idx = [robot.dof_index(n) for n in robot.joint_names]
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command_line": list(sys.argv),
        "robot": {
            **_file_entry(config.source),
            "name": config.name,
            "urdf": _digest(config.urdf, config.urdf_uri),
            "srdf": _digest(config.srdf, config.srdf_uri),
            "floating_base": bool(config.floating_base),
            "home": config.home,
        },
        "stack": stack,
        "controller": loop.controller.name,
        "backend": session.backend.name,
        "feedback": bool(loop.feedback),
        "rate": 1.0 / loop.dt,
        "dt": loop.dt,
        "joint_names": list(robot.joint_names),
        "joint_limits": {
            "lower": _finite(robot.q_lower[idx]),
            "upper": _finite(robot.q_upper[idx]),
            "velocity": _finite(robot.v_max[idx]),
        },
        "versions": package_versions(),
        "git": git_info(),
        "host": host_info(),
    }
