"""A single-reader ring of fixed-size slots in anonymous shared memory
(:class:`~cartesio_cli.memfd.Segment`: nothing in ``/dev/shm``, nothing left after a crash).

The control side writes rows and small events into slots without a system call or a lock
held across I/O; the writer process reads them. A full ring never blocks a real-time
writer: the record is dropped and counted (``block=True`` waits instead, for offline runs).

Header (int64): write count, read count, dropped records, slot count, slot width (float64).
Slot: kind, payload length, payload (a row of float64, or event bytes split over slots).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from cartesio_cli.memfd import Segment

HEADER_WORDS = 8
ROW, EVENT_PART, EVENT_END = 1.0, 2.0, 3.0
_WRITE, _READ, _DROPPED, _SLOTS, _WIDTH = range(5)


class Ring:
    """The mapped ring; :meth:`create` on the control side, :meth:`attach` in the writer."""

    def __init__(self, segment: Segment, slots: int = 0, width: int = 0) -> None:
        self.segment = segment
        words = segment.size // 8
        self._map = np.frombuffer(segment.map, dtype=np.float64, count=words)
        self._head = self._map[:HEADER_WORDS].view(np.int64)
        if slots:
            self._head[:] = 0
            self._head[_SLOTS], self._head[_WIDTH] = slots, width
        self.slots = int(self._head[_SLOTS])
        self.width = int(self._head[_WIDTH])
        self._data = self._map[HEADER_WORDS : HEADER_WORDS + self.slots * self.width].reshape(
            self.slots, self.width
        )
        self._lock = threading.Lock()

    @classmethod
    def create(cls, slots: int, width: int) -> Ring:
        """A new ring; give :attr:`fd` to the writer process (``pass_fds``)."""
        return cls(
            Segment.create(8 * (HEADER_WORDS + slots * width), "cartesio-record"), slots, width
        )

    @classmethod
    def attach(cls, fd: int) -> Ring:
        """Map the ring whose descriptor this process inherited."""
        return cls(Segment.from_fd(fd))

    @property
    def fd(self) -> int:
        """The segment's file descriptor."""
        return self.segment.fd

    # ------------------------------------------------------------------ counters
    @property
    def written(self) -> int:
        """Records committed so far."""
        return int(self._head[_WRITE])

    @property
    def read(self) -> int:
        """Records consumed so far."""
        return int(self._head[_READ])

    @property
    def dropped(self) -> int:
        """Records dropped because the ring was full."""
        return int(self._head[_DROPPED])

    @property
    def payload_floats(self) -> int:
        """Floats available for a row in one slot."""
        return self.width - 2

    # ------------------------------------------------------------------ writing
    def _wait_for(self, needed: int, block: bool, alive: threading.Event | None) -> bool:
        head = self._head
        while int(head[_WRITE]) - int(head[_READ]) + needed > self.slots:
            if not block or (alive is not None and not alive.is_set()):
                head[_DROPPED] += 1
                return False
            time.sleep(0.0005)
        return True

    def put_row(
        self, row: np.ndarray, block: bool = False, alive: threading.Event | None = None
    ) -> bool:
        """Copy ``row`` into the next slot; False if it was dropped (ring full)."""
        with self._lock:
            if not self._wait_for(1, block, alive):
                return False
            w = int(self._head[_WRITE])
            slot = self._data[w % self.slots]
            slot[2 : 2 + row.size] = row
            slot[1] = row.size
            slot[0] = ROW
            self._head[_WRITE] = w + 1
            return True

    def put_event(
        self, payload: bytes, block: bool = False, alive: threading.Event | None = None
    ) -> bool:
        """Write ``payload`` over as many slots as it needs; False if dropped."""
        capacity = self.payload_floats * 8
        parts = [payload[i : i + capacity] for i in range(0, len(payload), capacity)] or [b""]
        if len(parts) > self.slots:
            self._head[_DROPPED] += 1
            return False
        with self._lock:
            if not self._wait_for(len(parts), block, alive):
                return False
            w = int(self._head[_WRITE])
            for k, part in enumerate(parts):
                slot = self._data[(w + k) % self.slots]
                view = slot[2:].view(np.uint8)
                view[: len(part)] = np.frombuffer(part, dtype=np.uint8)
                slot[0] = EVENT_END if k == len(parts) - 1 else EVENT_PART
                slot[1] = len(part)
            self._head[_WRITE] = w + len(parts)
            return True

    # ------------------------------------------------------------------ reading
    def pending(self) -> int:
        """Records written and not yet read."""
        return int(self._head[_WRITE]) - int(self._head[_READ])

    def slot(self, index: int) -> np.ndarray:
        """The slot of record ``index`` (valid until :meth:`release`)."""
        return self._data[index % self.slots]

    def release(self, upto: int) -> None:
        """Mark records before ``upto`` as read."""
        self._head[_READ] = upto
