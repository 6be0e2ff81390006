"""Controller implementations found by name through entry points (``cartesio.controllers``).

A package adds a controller by declaring, in its ``pyproject.toml``::

    [project.entry-points."cartesio.controllers"]
    mine = "my_package.module:MyController"

The class is built as ``MyController(robot, problem, dt)`` and must implement the
:class:`~cartesio_cli.interface.base.CartesianInterface` API.
"""

from __future__ import annotations

import importlib.metadata
from typing import Any

from cartesio_cli.errors import CartesioError, close_matches

GROUP = "cartesio.controllers"


def available_controllers() -> list[str]:
    """Names of every registered controller implementation."""
    return sorted({ep.name for ep in importlib.metadata.entry_points(group=GROUP)})


def controller_class(name: str) -> Any:
    """The class registered as ``name``; a clear error with close matches otherwise."""
    for ep in importlib.metadata.entry_points(group=GROUP):
        if ep.name == name:
            try:
                return ep.load()
            except Exception as exc:  # a broken plugin must not take the caller down
                raise CartesioError(
                    f"controller '{name}' ({ep.value}) failed to load: {exc}"
                ) from None
    names = available_controllers()
    raise CartesioError(
        f"unknown controller '{name}' (available: {', '.join(names) or 'none'})",
        suggestions=close_matches(name, names),
    )
