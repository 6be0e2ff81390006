"""The collision cache: fitted capsules and sampled pair distances, computed once per robot.

One JSON file per robot, next to the robot file (``centauro.yaml`` →
``centauro.collision.json``; next to the URDF when there is no robot file), or, when that
folder is not writable, in ``$XDG_CACHE_HOME/cartesio/collision/`` (``~/.cache/...``). The
file maps content keys (SHA-256 of everything the entry was computed from: the URDF text,
its mesh files' sizes, the model's joint set and limits, the algorithm's version) to entries;
a key that is not in the file is computed and added (the :data:`MAX_ENTRIES` most recent are
kept). Writes go to a temporary file renamed over the old one, so a reader never sees half a
file; an unreadable or foreign file is treated as empty and rewritten.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

#: Entries kept per file (a robot used with a few collision URDFs or joint subsets).
MAX_ENTRIES = 4
FORMAT = "cartesio-collision-cache/1"


def content_key(*parts: bytes | str) -> str:
    """SHA-256 (hex) of the parts, each length-prefixed (no two part lists collide)."""
    digest = hashlib.sha256()
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def file_sizes(files: Iterable[tuple[str, Path]]) -> str:
    """``name:size`` of each ``(name, path)`` (missing ones say so): a cheap stand-in for the
    files' contents. ``name`` is how the file is referred to (a URI), so that the key is the
    same wherever the files are installed."""
    lines = []
    for name, path in sorted(set(files)):
        try:
            lines.append(f"{name}:{os.path.getsize(path)}")
        except OSError:
            lines.append(f"{name}:missing")
    return "\n".join(lines)


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/cartesio/collision`` (``~/.cache/cartesio/collision``)."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "cartesio" / "collision"


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".cartesio-probe-"):
            return True
    except OSError:
        return False


def cache_path(next_to: Path) -> Path:
    """Where the cache of the robot file (or URDF) ``next_to`` lives; see the module doc."""
    name = f"{next_to.stem}.collision.json"
    if _writable(next_to.parent):
        return next_to.parent / name
    tag = hashlib.sha256(str(next_to.resolve()).encode()).hexdigest()[:10]
    return user_cache_dir() / f"{next_to.stem}-{tag}.collision.json"


def _read(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        return {}
    entries = data.get("entries")
    return entries if isinstance(entries, dict) else {}


def _write(path: Path, entries: dict[str, Any]) -> None:
    text = json.dumps({"format": FORMAT, "entries": entries}, indent=1)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "w") as out:
            out.write(text + "\n")
        os.chmod(tmp, 0o644)  # a shared file (mkstemp makes it private)
        os.replace(tmp, path)
    except OSError:  # a cache that cannot be written costs time, not correctness
        with contextlib.suppress(OSError, UnboundLocalError):
            os.unlink(tmp)


def cached(path: Path, key: str, compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """The entry ``key`` of the cache file ``path``, computed (and stored) if missing."""
    entries = _read(path)
    entry = entries.get(key)
    if isinstance(entry, dict):
        return entry
    entry = compute()
    entries = _read(path)  # another process may have added entries meanwhile
    entries.pop(key, None)
    entries[key] = entry
    while len(entries) > MAX_ENTRIES:
        entries.pop(next(iter(entries)))
    _write(path, entries)
    return entry
