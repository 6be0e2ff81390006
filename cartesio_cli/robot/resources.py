"""Resolve ``package://`` URIs and paths of robot description files.

One resolver for every reader (robot files, Pinocchio, the viewers, the MuJoCo scene, the
benchmarks). ``package://<name>/<rest>`` is looked up in these folders, in this order, and
the first one holding ``<rest>`` wins:

1. the folders listed in ``CARTESIO_PACKAGE_PATH``, then in ``ROS_PACKAGE_PATH``
   (each entry is either a folder holding ``<name>/`` or the package folder itself);
2. the folders around the referring file, innermost first: a URDF inside
   ``.../<name>/urdf/`` finds the meshes of its own package without any setting;
3. the ``share/`` folder of installed robot data (example-robot-data's cmeel prefix).
"""

from __future__ import annotations

import importlib.metadata
import os
from functools import cache
from pathlib import Path

from cartesio_cli.errors import CartesioError

PACKAGE_PATH_ENV = "CARTESIO_PACKAGE_PATH"
PACKAGE_SCHEME = "package://"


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


def _env_roots() -> list[Path]:
    roots: list[Path] = []
    for var in (PACKAGE_PATH_ENV, "ROS_PACKAGE_PATH"):
        roots += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    return roots


def package_dirs(name: str, near: Path | None = None) -> list[Path]:
    """Every existing folder of package ``name``, in the search order of this module.

    ``near`` is the folder of the referring file (its ancestors are step 2).
    """
    candidates = [c for root in _env_roots() for c in (root / name, root) if c.name == name]
    if near is not None:
        folder = near.resolve()
        candidates += [p for p in (folder, *folder.parents) if p.name == name]
    candidates += [root / name for root in _installed_share_dirs()]
    found: list[Path] = []
    for candidate in candidates:
        if candidate.is_dir() and candidate not in found:
            found.append(candidate)
    return found


def resolve_uri(uri: str | Path, relative_to: Path | None = None) -> Path:
    """Turn ``package://pkg/file``, ``file:///abs`` or a (relative) path into an existing path.

    ``relative_to`` is the folder of the file that holds the URI (e.g. the URDF's folder for
    its meshes): relative paths start there, and its ancestors are searched for packages.
    """
    text = str(uri)
    if text.startswith(PACKAGE_SCHEME):
        package, _, rest = text[len(PACKAGE_SCHEME) :].partition("/")
        dirs = package_dirs(package, relative_to)
        if not dirs:
            raise CartesioError(
                f"cannot resolve '{text}': package '{package}' not found "
                f"(searched {PACKAGE_PATH_ENV}, ROS_PACKAGE_PATH, the folders around the "
                "referring file and installed robot data)"
            )
        path = next((d / rest for d in dirs if (d / rest).exists()), dirs[0] / rest)
    elif text.startswith("file://"):
        path = Path(text[len("file://") :])
    else:
        path = Path(text).expanduser()
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
    if not path.exists():
        raise CartesioError(f"file not found: {path}")
    return path.resolve()
