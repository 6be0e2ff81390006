"""Shared-memory channels between the control process and its clients.

Two lock-free structures, each in an anonymous memory file (``memfd_create``) whose file
descriptor travels over a Unix socket (:mod:`~cartesio_cli.realtime.protocol`): nothing is
ever named in ``/dev/shm``, so no exit path — ``kill -9`` of any process included — can leave
a segment behind; the kernel frees the memory when the last process holding it ends.

* :class:`BroadcastRing` — one writer (the control loop), any number of readers, fixed-size
  slots holding rows of float64 (snapshots) and byte events (replies, strings, layouts). The
  writer never waits for a reader: a reader that falls a whole ring behind loses the oldest
  records and counts them. Each slot carries a sequence number written before and after its
  payload (a per-slot seqlock), so a reader never takes a torn record for a whole one.
* :class:`ByteQueue` — one producer (a client), one consumer (the loop), bounded, for
  length-prefixed messages (commands). A full queue refuses the message at once.

Both rely on the word-sized, aligned stores of x86-64 and AArch64 being atomic and, on x86-64,
seen in program order (total store order); NumPy writes each counter with one such store.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from cartesio_cli.memfd import Segment

# Slot kinds. An event over several slots is FIRST, PART..., END; in one slot it is ONLY.
ROW, EVENT_PART, EVENT_END, EVENT_FIRST, EVENT_ONLY = 1, 2, 3, 4, 5
SLOT_HEAD = 3  # sequence number, kind, payload length (in float64 words)
RING_HEAD = 16  # int64 words: see _WRITTEN.. below
_WRITTEN, _SLOTS, _WIDTH, _STATUS = 0, 1, 2, 4  # status words start at _STATUS
STATUS_WORDS = RING_HEAD - _STATUS


@dataclass
class Record:
    """One record read from a :class:`BroadcastRing`: a row (``row``) or an event (``data``)."""

    index: int
    row: np.ndarray | None = None
    data: bytes | None = None


class BroadcastRing:
    """Single-writer, many-reader ring of fixed-size slots (see the module docstring).

    ``status`` is a small array of int64 counters the writer updates in place (ticks,
    overruns...; their meaning belongs to the user of the ring).
    """

    def __init__(self, segment: Segment) -> None:
        self.segment = segment
        words = np.frombuffer(segment.map, dtype=np.int64)
        self._head = words[:RING_HEAD]
        self.slots = int(self._head[_SLOTS])
        self.width = int(self._head[_WIDTH])
        body = np.frombuffer(segment.map, dtype=np.float64, offset=RING_HEAD * 8)
        self._data = body[: self.slots * self.width].reshape(self.slots, self.width)
        self._seq = words[RING_HEAD:].reshape(-1, self.width)[: self.slots, 0]
        self.status = self._head[_STATUS:RING_HEAD]

    @classmethod
    def create(cls, slots: int, payload: int) -> BroadcastRing:
        """A ring of ``slots`` slots carrying up to ``payload`` float64 each."""
        width = payload + SLOT_HEAD
        segment = Segment.create(8 * (RING_HEAD + slots * width), "cartesio-snapshots")
        head = np.frombuffer(segment.map, dtype=np.int64, count=RING_HEAD)
        head[_SLOTS], head[_WIDTH] = slots, width
        del head
        return cls(segment)

    @property
    def fd(self) -> int:
        """The segment's file descriptor (to send to a reader)."""
        return self.segment.fd

    @property
    def written(self) -> int:
        """Records committed so far."""
        return int(self._head[_WRITTEN])

    @property
    def payload_floats(self) -> int:
        """Float64 words one slot carries."""
        return self.width - SLOT_HEAD

    # ------------------------------------------------------------------ writer
    def _begin(self, index: int) -> np.ndarray:
        slot = self._data[index % self.slots]
        self._seq[index % self.slots] = -(index + 1)  # being written: readers skip it
        return slot

    def _commit(self, index: int) -> None:
        self._seq[index % self.slots] = index + 1
        self._head[_WRITTEN] = index + 1

    def put_row(self, row: np.ndarray) -> None:
        """Publish a row of float64 (never blocks)."""
        index = int(self._head[_WRITTEN])
        slot = self._begin(index)
        slot[1] = ROW
        slot[2] = row.size
        slot[SLOT_HEAD : SLOT_HEAD + row.size] = row
        self._commit(index)

    def put_event(self, payload: bytes) -> bool:
        """Publish bytes over as many slots as they need; False if larger than the ring."""
        capacity = self.payload_floats * 8
        parts = [payload[i : i + capacity] for i in range(0, len(payload), capacity)] or [b""]
        if len(parts) > self.slots // 2:
            return False
        last = len(parts) - 1
        for k, part in enumerate(parts):
            index = int(self._head[_WRITTEN])
            slot = self._begin(index)
            slot[1] = (
                EVENT_ONLY
                if last == 0
                else EVENT_FIRST
                if k == 0
                else EVENT_END
                if k == last
                else EVENT_PART
            )
            slot[2] = len(part)
            slot[SLOT_HEAD:].view(np.uint8)[: len(part)] = np.frombuffer(part, dtype=np.uint8)
            self._commit(index)
        return True

    # ------------------------------------------------------------------ readers
    def reader(self, from_start: bool = False) -> RingReader:
        """A cursor starting at the next record (or at the oldest one still in the ring)."""
        start = max(0, self.written - self.slots + 1) if from_start else self.written
        return RingReader(self, start)

    def read(self, index: int) -> tuple[int, np.ndarray] | None:
        """Record ``index``'s kind and a private copy of its payload words; ``None`` if the
        slot no longer (or not yet) holds that record, or was overwritten while copying."""
        i = index % self.slots
        if int(self._seq[i]) != index + 1:
            return None
        slot = self._data[i]
        kind, length = int(slot[1]), int(slot[2])
        if kind == ROW:
            payload = slot[SLOT_HEAD : SLOT_HEAD + min(length, self.payload_floats)].copy()
        else:
            payload = slot[SLOT_HEAD:].view(np.uint8)[: min(length, 8 * self.payload_floats)]
            payload = payload.copy()
        if int(self._seq[i]) != index + 1:
            return None  # the writer lapped this reader while it was copying
        return kind, payload

    def close(self) -> None:
        """Unmap the ring."""
        del self._head, self._data, self._seq, self.status
        self.segment.close()


class RingReader:
    """One reader's cursor on a :class:`BroadcastRing`; :attr:`lost` counts what it missed."""

    def __init__(self, ring: BroadcastRing, start: int) -> None:
        self.ring = ring
        self.next = start
        self.lost = 0
        self._parts: list[bytes] | None = None  # the event being reassembled, from its FIRST

    def poll(self, limit: int = 10_000) -> Iterator[Record]:
        """The records committed since the last poll, oldest first (events reassembled)."""
        ring = self.ring
        for _ in range(limit):
            written = ring.written
            if self.next >= written:
                return
            if written - self.next >= ring.slots:  # lapped: skip to what is still there
                skip = written - ring.slots + 1 - self.next
                self.lost += skip
                self.next += skip
                self._parts = None
            got = ring.read(self.next)
            index = self.next
            self.next += 1
            if got is None:
                self.lost += 1
                self._parts = None
                continue
            kind, payload = got
            if kind == ROW:
                yield Record(index, row=payload)
            elif kind == EVENT_ONLY:
                yield Record(index, data=payload.tobytes())
            elif kind == EVENT_FIRST:
                self._parts = [payload.tobytes()]
            elif self._parts is None:  # the rest of an event whose start was lost: drop it
                self.lost += 1
            elif kind == EVENT_PART:
                self._parts.append(payload.tobytes())
            elif kind == EVENT_END:
                data = b"".join(self._parts) + payload.tobytes()
                self._parts = None
                yield Record(index, data=data)


class ByteQueue:
    """A bounded single-producer, single-consumer queue of messages (bytes) in shared memory.

    Header: bytes written, bytes read (int64, each owned by one side); then ``capacity``
    bytes of data holding 4-byte length prefixes and payloads, wrapping around.
    """

    HEAD = 16

    def __init__(self, segment: Segment) -> None:
        self.segment = segment
        self._head = np.frombuffer(segment.map, dtype=np.int64, count=2)
        self._bytes = np.frombuffer(segment.map, dtype=np.uint8, offset=self.HEAD)
        self.capacity = self._bytes.size

    @classmethod
    def create(cls, capacity: int = 1 << 20) -> ByteQueue:
        """A new queue of ``capacity`` bytes."""
        return cls(Segment.create(cls.HEAD + capacity, "cartesio-commands"))

    @property
    def fd(self) -> int:
        """The segment's file descriptor (to send to the consumer)."""
        return self.segment.fd

    @property
    def max_message(self) -> int:
        """The largest message the queue can ever take."""
        return self.capacity // 2

    def _copy_in(self, position: int, data: bytes) -> None:
        start = position % self.capacity
        first = min(len(data), self.capacity - start)
        src = np.frombuffer(data, dtype=np.uint8)
        self._bytes[start : start + first] = src[:first]
        self._bytes[: len(data) - first] = src[first:]

    def _copy_out(self, position: int, size: int) -> bytes:
        start = position % self.capacity
        first = min(size, self.capacity - start)
        return self._bytes[start : start + first].tobytes() + self._bytes[: size - first].tobytes()

    def put(self, message: bytes) -> bool:
        """Append a message (producer side); False if there is no room for it now."""
        size = 4 + len(message)
        written, read = int(self._head[0]), int(self._head[1])
        if len(message) > self.max_message or written + size - read > self.capacity:
            return False
        self._copy_in(written, len(message).to_bytes(4, "little") + message)
        self._head[0] = written + size
        return True

    def get_all(self, limit: int = 256) -> list[bytes]:
        """Up to ``limit`` messages, oldest first (consumer side; never blocks)."""
        messages: list[bytes] = []
        written, read = int(self._head[0]), int(self._head[1])
        if not 0 <= written - read <= self.capacity:  # a corrupt header: drop everything
            self._head[1] = written
            return messages
        while read < written and len(messages) < limit:
            size = int.from_bytes(self._copy_out(read, 4), "little")
            if size > self.max_message or read + 4 + size > written:
                read = written  # a corrupt message: skip the rest
                break
            messages.append(self._copy_out(read + 4, size))
            read += 4 + size
        self._head[1] = read
        return messages

    @property
    def pending(self) -> int:
        """Bytes waiting to be read."""
        return int(self._head[0]) - int(self._head[1])

    def close(self) -> None:
        """Unmap the queue."""
        del self._head, self._bytes
        self.segment.close()
