"""Resolve ``package://`` URIs and paths of robot description files."""

from __future__ import annotations

import importlib.metadata
import os
from functools import cache
from pathlib import Path

from cartesio_cli.errors import CartesioError

PACKAGE_PATH_ENV = "CARTESIO_PACKAGE_PATH"


@cache
def _installed_share_dirs() -> tuple[Path, ...]:
    """``share/`` folders of installed distributions that ship ROS-style packages (cmeel)."""
    dirs: list[Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return ()
    for file in dist.files or ():
        parts = Path(str(file)).parts
        if len(parts) > 2 and parts[0] == "cmeel.prefix" and parts[1] == "share":
            dirs.append(Path(str(dist.locate_file(Path(*parts[:2])))))
            break
    return tuple(dirs)


def package_roots() -> list[Path]:
    """Folders searched for ``package://<name>/...``: env paths first, then installed data."""
    roots: list[Path] = []
    for var in (PACKAGE_PATH_ENV, "ROS_PACKAGE_PATH"):
        roots += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    return roots + list(_installed_share_dirs())


def find_package(name: str) -> Path | None:
    """The folder of package ``name``, or ``None``."""
    for root in package_roots():
        if (root / name).is_dir():
            return root / name
        if root.name == name and root.is_dir():
            return root
    return None


def resolve_uri(uri: str | Path, relative_to: Path | None = None) -> Path:
    """Turn ``package://pkg/file``, ``file:///abs`` or a (relative) path into an existing path."""
    text = str(uri)
    if text.startswith("package://"):
        package, _, rest = text[len("package://") :].partition("/")
        root = find_package(package)
        if root is None:
            raise CartesioError(
                f"cannot resolve '{text}': package '{package}' not found "
                f"(searched {PACKAGE_PATH_ENV}, ROS_PACKAGE_PATH and installed robot data)"
            )
        path = root / rest
    elif text.startswith("file://"):
        path = Path(text[len("file://") :])
    else:
        path = Path(text).expanduser()
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
    if not path.exists():
        raise CartesioError(f"file not found: {path}")
    return path.resolve()
