"""Reading YAML that a user (or anyone) wrote: lines kept, YAML 1.2 numbers, no bombs.

:func:`load_yaml` is the one reader of stack and robot files (and of YAML typed at a
prompt). Mappings remember the line of each key, so later errors can name it. ``1e-5`` is a
float, as users write it (YAML 1.1 reads it as a string). Input that would make the parser
or anything walking the result run away is refused with the line where it starts: nesting
deeper than :data:`MAX_DEPTH`, more than :data:`MAX_ALIASES` aliases, or a document that
aliases expand past :data:`MAX_NODES` nodes ("billion laughs"). A tab after a key's colon,
which YAML allows there but PyYAML's scanner does not, is read as a space.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from cartesio_cli.errors import CartesioError

MAX_DEPTH = 64
MAX_ALIASES = 1000
MAX_NODES = 200_000

_BRACKETS = re.compile(r"[\[\]{}]")
_TAB_AFTER_KEY = re.compile(r"(?m)^([ ]*(?:- +)?[A-Za-z0-9_.\-]+:)\t+")
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class LineDict(dict[str, Any]):
    """A YAML mapping that remembers the line of itself (``line``) and of each key."""

    line: int = 0
    lines: dict[str, int]


class _TooMuch(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with line numbers and bounds on depth and aliases."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _TooMuch(
                    f"more than {MAX_ALIASES} aliases (an alias bomb?)", event.start_mark
                )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _TooMuch(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> LineDict:
    loader.flatten_mapping(node)
    mapping = LineDict({str(k): v for k, v in loader.construct_mapping(node, deep=True).items()})
    mapping.line = node.start_mark.line + 1
    mapping.lines = {str(k.value): k.start_mark.line + 1 for k, _ in node.value}
    return mapping


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _expanded_size(root: yaml.Node) -> int:
    """Nodes the document holds once every alias is expanded (aliases share their node);
    a recursive alias (a node inside itself) counts as too many."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if key in sizes:
            continue
        children: list[yaml.Node] = []
        if isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [part for pair in node.value for part in pair]
        if children_done or not children:
            total = 1 + sum(sizes.get(id(child), 1) for child in children)
            sizes[key] = min(total, MAX_NODES + 1)
            open_nodes.discard(key)
            continue
        if key in open_nodes:
            return MAX_NODES + 1
        open_nodes.add(key)
        stack.append((node, True))
        for child in children:
            if id(child) in open_nodes:
                return MAX_NODES + 1  # an alias to an enclosing node: infinite
            if id(child) not in sizes:
                stack.append((child, False))
    return sizes[id(root)]


def _check_flow_depth(text: str, path: str | Path | None) -> None:
    """Refuse deeply nested ``[`` / ``{`` before parsing (PyYAML's scanner is quadratic in
    them: 5,000 levels take it half a second, 50,000 a minute)."""
    depth = 0
    for match in _BRACKETS.finditer(text):
        depth += 1 if match.group() in "[{" else -1
        if depth > MAX_DEPTH:
            line = text.count("\n", 0, match.start()) + 1
            raise CartesioError(f"YAML nested deeper than {MAX_DEPTH} levels", file=path, line=line)
        depth = max(depth, 0)


def load_yaml(text: str, path: str | Path | None = None) -> Any:
    """The data of one YAML document (mappings as :class:`LineDict`), or a clear error."""
    _check_flow_depth(text, path)
    loader: _Loader | None = None
    try:
        loader = _Loader(_TAB_AFTER_KEY.sub(r"\1 ", text))  # its reader checks the characters
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node) > MAX_NODES:
            raise _TooMuch(
                f"aliases expand it past {MAX_NODES} nodes (an alias bomb?)", node.start_mark
            )
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        text = f"YAML {problem}" if isinstance(exc, _TooMuch) else f"YAML syntax error: {problem}"
        raise CartesioError(text, file=path, line=mark.line + 1 if mark else None) from None
    except RecursionError:
        raise CartesioError(f"YAML nested deeper than {MAX_DEPTH} levels", file=path) from None
    finally:
        if loader is not None:
            loader.dispose()
