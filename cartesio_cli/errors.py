"""User-facing errors: one clear message naming the file, task and key, with close matches."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path

#: Longest name worth looking for misspellings of (a longer one is not a typo).
MAX_SUGGESTED_NAME = 100
#: Longest message printed (a last resort: rules quote inputs short themselves).
MAX_MESSAGE = 2000


def close_matches(name: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """Names among ``candidates`` that look like a misspelling of ``name``."""
    if not isinstance(name, str) or len(name) > MAX_SUGGESTED_NAME:
        return []
    return difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.6)


class CartesioError(Exception):
    """An error the user can fix: bad YAML, unknown link, invalid reference, ...

    The message reads ``file:line: task 'T', key 'K': what is wrong (did you mean 'X'?)``,
    with every part that is known.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        line: int | None = None,
        task: str | None = None,
        key: str | None = None,
        suggestions: Iterable[str] = (),
    ) -> None:
        self.message = message
        self.file = str(file) if file is not None else None
        self.line = line
        self.task = task
        self.key = key
        self.suggestions = list(suggestions)
        super().__init__(self.format())

    def format(self) -> str:
        """The full one-line message."""
        where = []
        if self.file:
            where.append(f"{self.file}:{self.line}" if self.line else self.file)
        context = []
        if self.task:
            context.append(f"task '{self.task}'")
        if self.key:
            context.append(f"key '{self.key}'")
        text = self.message
        if self.suggestions:
            text += " (did you mean " + " or ".join(f"'{s}'" for s in self.suggestions) + "?)"
        prefix = ": ".join(p for p in (" ".join(where), ", ".join(context)) if p)
        full = f"{prefix}: {text}" if prefix else text
        return full if len(full) <= MAX_MESSAGE else full[:MAX_MESSAGE] + "..."

    def located(self, *, file: str | Path | None = None, line: int | None = None) -> CartesioError:
        """A copy of this error with the file (and line) filled in when missing."""
        return CartesioError(
            self.message,
            file=self.file or file,
            line=self.line or line,
            task=self.task,
            key=self.key,
            suggestions=self.suggestions,
        )


def unknown_name_error(
    kind: str, name: str, candidates: Iterable[str], **where: object
) -> CartesioError:
    """``unknown <kind> 'name'`` with the closest candidates as suggestions."""
    return CartesioError(
        f"unknown {kind} '{name}'",
        suggestions=close_matches(name, candidates),
        **where,  # type: ignore[arg-type]
    )
