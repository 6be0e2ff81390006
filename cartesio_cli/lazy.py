"""Packages whose public names load on first use (PEP 562), so light entry points stay light."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from importlib import import_module
from typing import Any


def lazy_getattr(package: str, homes: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package``: ``homes`` maps each public name to the
    module that defines it, imported the first time the name is read."""

    def load(name: str) -> Any:
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(import_module(home), name)

    return load


def lazy_exports(
    package: str, modules: Mapping[str, Iterable[str]]
) -> tuple[list[str], Callable[[str], Any]]:
    """``__all__`` and ``__getattr__`` for ``package``: ``modules`` maps each module to the
    public names it defines, each imported the first time it is read (:func:`lazy_getattr`)."""
    homes = {name: module for module, names in modules.items() for name in names}
    return sorted(homes), lazy_getattr(package, homes)
