"""Diff two recordings topic by topic: where, and by how much, they differ.

Messages are matched by topic and log time. Every numeric field (arrays included) is
compared with the absolute tolerance of its physical quantity (positions, velocities,
forces..., see :mod:`cartesio_cli.record.tolerance`), or one given for all numbers or per
topic pattern; strings must be equal. Wall-clock topics (``/cartesio/timing``) and the
metadata are left out by default. A topic fails when a matched message differs beyond its
tolerance, or when one bag has messages the other lacks.
"""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cartesio_cli.record import topics
from cartesio_cli.record.bag import Bag, recording_metadata
from cartesio_cli.record.tolerance import DEFAULT_DT, Tolerances

DEFAULT_IGNORE = (topics.TIMING, topics.METADATA)


@dataclass
class Flat:
    """A message as numbers (with field names) and strings."""

    values: np.ndarray
    fields: list[tuple[str, int]]  # (name, size) in order
    strings: list[tuple[str, str]]

    def field_at(self, index: int) -> str:
        """The field holding ``values[index]`` (``name[k]`` for arrays)."""
        start = 0
        for name, size in self.fields:
            if index < start + size:
                return name if size == 1 else f"{name}[{index - start}]"
            start += size
        return "?"


def flatten(msg: Any) -> Flat:
    """Numbers and strings of a deserialized message, depth first."""
    numbers: list[float] = []
    fields: list[tuple[str, int]] = []
    strings: list[tuple[str, str]] = []
    _walk(msg, "", numbers, fields, strings)
    return Flat(np.array(numbers, dtype=float), fields, strings)


_SCALARS = (float, int, bool)
_KEYS: dict[type, list[str]] = {}  # message class -> its field names


def _message_keys(kind: type) -> list[str]:
    keys = _KEYS.get(kind)
    if keys is None:
        keys = _KEYS[kind] = [k for k in kind.__dataclass_fields__ if k != "__msgtype__"]  # type: ignore[attr-defined]
    return keys


def _walk(
    value: Any,
    name: str,
    numbers: list[float],
    fields: list[tuple[str, int]],
    strings: list[tuple[str, str]],
) -> None:
    kind = type(value)
    if kind in _SCALARS or isinstance(value, np.number):
        numbers.append(float(value))
        fields.append((name, 1))
    elif kind is np.ndarray:
        flat = value.ravel()
        numbers.extend(flat.tolist())
        fields.append((name, flat.size))
    elif kind is str:
        strings.append((name, value))
    elif kind is list or kind is tuple:
        if all(type(item) is str for item in value):
            strings.append((name, "\x1f".join(value)))
            return
        for i, item in enumerate(value):
            _walk(item, f"{name}[{i}]", numbers, fields, strings)
    elif hasattr(value, "__dataclass_fields__"):
        prefix = f"{name}." if name else ""
        for key in _message_keys(kind):
            _walk(getattr(value, key), prefix + key, numbers, fields, strings)


@dataclass
class TopicDiff:
    """How one topic compares."""

    topic: str
    count_a: int = 0
    count_b: int = 0
    compared: int = 0
    max_abs: float = 0.0  # |a - b| of the number furthest beyond (or nearest) its tolerance
    max_field: str = ""
    max_time: float | None = None
    max_tolerance: float = 0.0  # the tolerance of max_field
    tolerance: float = 0.0  # the tolerance of first_field
    first_time: float | None = None  # first log time (s) beyond tolerance
    first_field: str = ""
    first_a: str = ""
    first_b: str = ""
    missing_a: int = 0  # messages in B without a match in A
    missing_b: int = 0

    @property
    def ok(self) -> bool:
        """Within tolerance, and the same messages on both sides."""
        return self.first_time is None and self.missing_a == 0 and self.missing_b == 0

    def note_first(self, time: float, name: str, a: Any, b: Any, tolerance: float = 0.0) -> None:
        """Remember the first difference beyond tolerance."""
        if self.first_time is None:
            self.first_time, self.first_field = time, name
            self.first_a, self.first_b = _short(a), _short(b)
            self.tolerance = tolerance


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.9g}"
    text = str(value)
    return text if len(text) <= 40 else text[:37] + "..."


@dataclass
class DiffReport:
    """Every compared topic, and the metadata keys that differ."""

    a: Path
    b: Path
    topics: list[TopicDiff] = field(default_factory=list)
    metadata_changes: list[str] = field(default_factory=list)
    only_in_a: list[str] = field(default_factory=list)
    only_in_b: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the bags agree within tolerance everywhere."""
        return all(t.ok for t in self.topics) and not self.only_in_a and not self.only_in_b

    @property
    def failures(self) -> list[TopicDiff]:
        """Topics beyond tolerance, earliest first."""
        bad = [t for t in self.topics if not t.ok]
        return sorted(bad, key=lambda t: (t.first_time is None, t.first_time or 0.0, t.topic))


def _selected(names: Iterable[str], only: Sequence[str], ignore: Sequence[str]) -> list[str]:
    chosen = []
    for name in sorted(names):
        if only and not any(fnmatch.fnmatchcase(name, p) for p in only):
            continue
        if any(fnmatch.fnmatchcase(name, p) for p in ignore):
            continue
        chosen.append(name)
    return chosen


def _metadata_changes(a: Path, b: Path) -> list[str]:
    try:
        ma, mb = recording_metadata(a), recording_metadata(b)
    except Exception:
        return []
    keys = [
        ("robot", "text"), ("stack", "text"), ("rate",), ("backend",), ("controller",),
        ("feedback",),
    ]  # fmt: skip
    changes = []
    for key in keys:
        va: Any = ma
        vb: Any = mb
        for k in key:
            va = va.get(k) if isinstance(va, dict) else None
            vb = vb.get(k) if isinstance(vb, dict) else None
        if va != vb:
            changes.append(".".join(key))
    return changes


def _collect(bag: Bag, names: list[str]) -> dict[str, dict[int, bytes]]:
    found: dict[str, dict[int, bytes]] = {name: {} for name in names}
    for topic, stamp, raw in bag.raw(names):
        found[topic][stamp] = raw
    return found


def diff_bags(
    a: str | Path,
    b: str | Path,
    tol: float | None = None,
    topic_tol: dict[str, float] | None = None,
    only: Sequence[str] = (),
    ignore: Sequence[str] = DEFAULT_IGNORE,
    quantity_tol: dict[str, float] | None = None,
) -> DiffReport:
    """Compare recording ``b`` against ``a``.

    Tolerances are per quantity (at ``a``'s control period) unless ``tol`` sets one for every
    number; ``topic_tol`` (pattern -> tolerance) and ``quantity_tol`` override parts.
    """
    a, b = Path(a), Path(b)
    tolerances = Tolerances(
        dt=run_period(a),
        uniform=tol,
        per_topic=dict(topic_tol or {}),
        per_quantity=dict(quantity_tol or {}),
    )
    report = DiffReport(a, b)
    with Bag(a) as bag_a, Bag(b) as bag_b:
        names_a = set(_selected(bag_a.topics, only, ignore))
        names_b = set(_selected(bag_b.topics, only, ignore))
        report.only_in_a = sorted(n for n in names_a - names_b if bag_a.topics[n][1])
        report.only_in_b = sorted(n for n in names_b - names_a if bag_b.topics[n][1])
        common = sorted(names_a & names_b)
        raw_a, raw_b = _collect(bag_a, common), _collect(bag_b, common)
        for name in common:
            report.topics.append(
                compare_topic(
                    name,
                    raw_a[name],
                    raw_b[name],
                    tolerances,
                    lambda raw, n=name: bag_a.deserialize(n, raw),  # type: ignore[misc]
                    lambda raw, n=name: bag_b.deserialize(n, raw),  # type: ignore[misc]
                )
            )
    report.metadata_changes = _metadata_changes(a, b)
    return report


def run_period(bag: Path) -> float:
    """The control period of a recorded run (its metadata), 1 ms if unknown."""
    try:
        dt = float(recording_metadata(bag).get("dt") or DEFAULT_DT)
    except Exception:  # a bag without metadata: compare at the default rate
        return DEFAULT_DT
    return dt if dt > 0 else DEFAULT_DT


def compare_topic(
    name: str,
    a: dict[int, bytes],
    b: dict[int, bytes],
    tolerances: Tolerances | float,
    decode_a: Callable[[bytes], Any],
    decode_b: Callable[[bytes], Any],
) -> TopicDiff:
    """Compare the messages of one topic, matched by log time (ns).

    Byte-identical messages are equal without decoding; others are compared field by field
    (other writers may pad differently).
    """
    if not isinstance(tolerances, Tolerances):
        tolerances = Tolerances(uniform=float(tolerances))
    result = TopicDiff(name, count_a=len(a), count_b=len(b))
    result.missing_b = len(a.keys() - b.keys())
    result.missing_a = len(b.keys() - a.keys())
    limits = _FieldLimits(name, tolerances)
    for stamp in sorted(a.keys() & b.keys()):
        result.compared += 1
        if a[stamp] == b[stamp]:
            continue
        _compare_message(
            result, stamp / 1e9, flatten(decode_a(a[stamp])), flatten(decode_b(b[stamp])), limits
        )
    return result


class _FieldLimits:
    """The tolerance of every number of a message layout (cached per layout)."""

    def __init__(self, topic: str, tolerances: Tolerances) -> None:
        self.override = tolerances.topic_override(topic)
        self.tolerances = tolerances
        self._cache: dict[tuple[tuple[str, int], ...], tuple[np.ndarray, np.ndarray]] = {}

    def of(self, flat: Flat) -> np.ndarray:
        """Each number's tolerance."""
        return self._arrays(flat)[0]

    def divisor(self, flat: Flat) -> np.ndarray:
        """What to divide differences by to rank them (exact fields: a tiny number)."""
        return self._arrays(flat)[1]

    def _arrays(self, flat: Flat) -> tuple[np.ndarray, np.ndarray]:
        key = tuple(flat.fields)
        cached = self._cache.get(key)
        if cached is None:
            parts = [
                np.full(size, self.override if self.override is not None else
                        self.tolerances.of_field(field_name)[1])
                for field_name, size in flat.fields
            ]  # fmt: skip
            limits = np.concatenate(parts) if parts else np.zeros(0)
            cached = self._cache[key] = (limits, np.where(limits > 0, limits, 1e-300))
        return cached


def _compare_message(result: TopicDiff, t: float, fa: Flat, fb: Flat, limits: _FieldLimits) -> None:
    if fa.strings != fb.strings:
        for (key, sa), (_, sb) in zip(fa.strings, fb.strings, strict=False):
            if sa != sb:
                result.note_first(t, key, sa, sb)
                break
        else:
            result.note_first(t, "(strings)", len(fa.strings), len(fb.strings))
    if fa.fields != fb.fields:
        result.note_first(t, "(layout)", fa.fields[:3], fb.fields[:3])
        return
    delta = np.abs(fa.values - fb.values)
    if delta.size == 0:
        return
    if not np.isfinite(delta).all():  # NaN equals NaN, anything else against NaN differs
        both_nan = np.isnan(fa.values) & np.isnan(fb.values)
        delta = np.where(both_nan, 0.0, np.nan_to_num(delta, nan=np.inf))
    tolerance = limits.of(fa)
    # How far beyond its own tolerance each number is (exact fields: any difference counts).
    excess = delta / limits.divisor(fa)
    worst = int(np.argmax(excess))
    if result.max_time is None or excess[worst] > _ratio(result.max_abs, result.max_tolerance):
        result.max_abs = float(delta[worst])
        result.max_field = fa.field_at(worst)
        result.max_time = t
        result.max_tolerance = float(tolerance[worst])
    beyond = np.flatnonzero(delta > tolerance)
    if beyond.size:
        i = int(beyond[0])
        result.note_first(
            t, fa.field_at(i), float(fa.values[i]), float(fb.values[i]), float(tolerance[i])
        )


def _ratio(delta: float, tolerance: float) -> float:
    return delta / (tolerance if tolerance > 0 else 1e-300)


def report_json(report: DiffReport) -> str:
    """The report as JSON (for CI artefacts)."""
    return json.dumps(
        {
            "a": str(report.a),
            "b": str(report.b),
            "ok": report.ok,
            "metadata_changes": report.metadata_changes,
            "only_in_a": report.only_in_a,
            "only_in_b": report.only_in_b,
            "topics": [{**t.__dict__, "ok": t.ok} for t in report.topics],
        },
        indent=2,
    )
