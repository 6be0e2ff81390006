"""Batch CDR serialization through templates: constant bytes plus numeric patches.

Most of a recorded message never changes from one tick to the next (frame ids, joint names,
task names, array lengths): only numbers do. A :class:`CdrTemplate` lays a message out once
(little-endian CDR as ROS 2 writes it, with its 4-byte encapsulation header) and remembers
where each numeric field goes; :func:`fill` then writes a whole batch of messages with a few
NumPy copies, without a per-field Python loop. Tests check the output against rosbags'
own serializer.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian


@dataclass(frozen=True)
class Patch:
    """``count`` values of ``dtype`` taken from source ``key``, written at byte ``offset``."""

    offset: int
    key: str
    dtype: str
    count: int


@dataclass
class CdrTemplate:
    """A message layout: call the field methods in the message definition's order."""

    buf: bytearray = field(default_factory=lambda: bytearray(_HEADER))
    patches: list[Patch] = field(default_factory=list)

    # ------------------------------------------------------------------ layout
    def _align(self, size: int) -> None:
        pad = -(len(self.buf) - len(_HEADER)) % size
        self.buf += b"\x00" * pad

    def _number(self, dtype: str, key: str | None, value: float | int, count: int = 1) -> None:
        item = np.dtype(dtype)
        self._align(item.itemsize)
        if key is not None:
            self.patches.append(Patch(len(self.buf), key, dtype, count))
        self.buf += np.full(count, value, dtype=item).tobytes()

    def f64(self, key: str | None = None, value: float = 0.0) -> None:
        """A ``float64`` (patched from ``key`` if given)."""
        self._number("<f8", key, value)

    def f64_array(self, key: str | None, count: int, value: float = 0.0) -> None:
        """A fixed ``float64[count]`` (e.g. a Point's x, y, z are three of these in a row)."""
        if count:
            self._number("<f8", key, value, count)

    def f64_seq(self, key: str | None, count: int) -> None:
        """A ``float64[]`` of a fixed length ``count``."""
        self.u32(value=count)
        self.f64_array(key, count)

    def i32(self, key: str | None = None, value: int = 0) -> None:
        """An ``int32``."""
        self._number("<i4", key, value)

    def u32(self, key: str | None = None, value: int = 0) -> None:
        """A ``uint32``."""
        self._number("<u4", key, value)

    def u64(self, key: str | None = None, value: int = 0) -> None:
        """A ``uint64``."""
        self._number("<u8", key, value)

    def boolean(self, key: str | None = None, value: bool = False) -> None:
        """A ``bool`` (one byte)."""
        self._number("u1", key, int(value))

    def string(self, text: str) -> None:
        """A constant ``string``."""
        data = text.encode()
        self.u32(value=len(data) + 1)
        self.buf += data + b"\x00"

    def strings(self, texts: Iterable[str]) -> None:
        """A constant ``string[]``."""
        items = list(texts)
        self.u32(value=len(items))
        for text in items:
            self.string(text)

    def stamp(self, key: str = "stamp") -> None:
        """A ``builtin_interfaces/Time`` patched from ``<key>.sec`` and ``<key>.nanosec``."""
        self.i32(f"{key}.sec")
        self.u32(f"{key}.nanosec")

    def header(self, frame_id: str, key: str = "stamp") -> None:
        """A ``std_msgs/Header``."""
        self.stamp(key)
        self.string(frame_id)

    def pose(self, key: str) -> None:
        """A ``geometry_msgs/Pose`` from ``<key>.position`` (3) and ``<key>.orientation`` (4)."""
        self.f64_array(f"{key}.position", 3)
        self.f64_array(f"{key}.orientation", 4)

    def twist(self, key: str) -> None:
        """A ``geometry_msgs/Twist`` from ``<key>`` (6: linear then angular)."""
        self.f64_array(key, 6)

    def transform(self, key: str) -> None:
        """A ``geometry_msgs/Transform`` (translation 3, rotation 4)."""
        self.pose(key)

    @property
    def size(self) -> int:
        """Serialized size in bytes."""
        return len(self.buf)


def stamps(times: np.ndarray, key: str = "stamp") -> dict[str, np.ndarray]:
    """``<key>.sec`` / ``<key>.nanosec`` sources for times in seconds."""
    ns = np.round(np.asarray(times, dtype=float) * 1e9).astype(np.int64)
    return {f"{key}.sec": ns // 1_000_000_000, f"{key}.nanosec": ns % 1_000_000_000}


def fill(template: CdrTemplate, sources: Mapping[str, np.ndarray], rows: int) -> np.ndarray:
    """``rows`` serialized messages as a ``(rows, size)`` uint8 array.

    ``sources[key]`` has shape ``(rows,)`` or ``(rows, count)`` for every patch key.
    """
    out = np.empty((rows, template.size), dtype=np.uint8)
    out[:] = np.frombuffer(bytes(template.buf), dtype=np.uint8)
    for patch in template.patches:
        values = np.ascontiguousarray(
            np.asarray(sources[patch.key]).reshape(rows, patch.count), dtype=patch.dtype
        )
        width = values.dtype.itemsize * patch.count
        out[:, patch.offset : patch.offset + width] = values.view(np.uint8).reshape(rows, width)
    return out
