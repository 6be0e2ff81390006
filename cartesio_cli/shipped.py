"""Files shipped with cartesio: robots, stacks, behaviours and the ROS 2 interface definitions.

In a checkout they are the repository's top-level ``robots/``, ``stacks/``, ``behaviors/`` and
``interfaces/`` folders; a wheel carries copies of them as ``cartesio_cli/share/...`` (see
``pyproject.toml``). Everything that reads them asks here, so both layouts work.
"""

from __future__ import annotations

from pathlib import Path

from cartesio_cli.errors import CartesioError, close_matches

FOLDERS = ("robots", "stacks", "behaviors", "interfaces")
_PACKAGE = Path(__file__).resolve().parent


def shipped_root() -> Path:
    """The folder holding ``robots/``, ``stacks/``, ``behaviors/`` and ``interfaces/``."""
    installed = _PACKAGE / "share"
    return installed if (installed / "stacks").is_dir() else _PACKAGE.parent


def shipped(*parts: str) -> Path:
    """A shipped file or folder, e.g. ``shipped("stacks", "panda.yaml")``."""
    return shipped_root().joinpath(*parts)


def msg_definitions(package: str = "cartesio_msgs") -> dict[str, str]:
    """``.msg`` text of a shipped interface package's messages, by type name."""
    folder = shipped("interfaces", package, "msg")
    return {path.stem: path.read_text() for path in sorted(folder.glob("*.msg"))}


def find_shipped(name: str, folder: str, suffix: str) -> Path | None:
    """A shipped file by bare name (``panda`` -> ``stacks/panda.yaml``), or None."""
    candidate = shipped(folder, name if name.endswith(suffix) else name + suffix)
    return candidate if candidate.is_file() else None


def unknown_shipped(name: str, folder: str, suffix: str) -> CartesioError:
    """The error for a name that is neither a file nor a shipped example."""
    names = sorted(p.stem for p in shipped(folder).glob(f"*{suffix}"))
    return CartesioError(
        f"no file '{name}', and no shipped {folder[:-1]} of that name "
        f"(shipped: {', '.join(names)})",
        suggestions=close_matches(Path(name).stem, names),
    )
