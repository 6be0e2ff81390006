"""The shared-memory channels (cartesio_cli/realtime/shm.py), on real memfd segments.

BroadcastRing: single writer, many readers, per-slot seqlock; ByteQueue: bounded SPSC queue of
length-prefixed messages. The concurrent tests run the writer in a child process that maps
the same segment from an inherited file descriptor.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cartesio_cli.realtime.shm import BroadcastRing, ByteQueue, Record, Segment

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- helpers
def drain(reader) -> list[Record]:
    """Every record a reader has pending (several polls, in case one hits its limit)."""
    records: list[Record] = []
    while True:
        got = list(reader.poll())
        if not got:
            return records
        records.extend(got)


def ring_view(ring: BroadcastRing) -> BroadcastRing:
    """An independent mapping of the same ring (as a reader process would open it)."""
    return BroadcastRing(Segment.from_fd(os.dup(ring.fd)))


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Fail (instead of hanging) if the body runs longer than ``seconds``."""

    def expired(signum, frame):
        raise TimeoutError(f"did not return within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def event_payload(k: int, size: int) -> bytes:
    """Bytes of length ``size`` that encode ``k`` throughout."""
    return (k.to_bytes(4, "little") * (size // 4 + 1))[:size]


# The writer process: maps the ring from the inherited fd and writes as fast as it can.
WRITER = """
import sys
import numpy as np
from cartesio_cli.realtime.shm import BroadcastRing, Segment

fd, n, mode, size = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
ring = BroadcastRing(Segment.from_fd(fd))
if mode == "rows":
    width = ring.payload_floats
    for k in range(n):
        ring.put_row(np.full(width, float(k)))
else:
    for k in range(n):
        assert ring.put_event((k.to_bytes(4, "little") * (size // 4 + 1))[:size])
"""


def spawn_writer(ring: BroadcastRing, n: int, mode: str, size: int = 0) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(
        [sys.executable, "-c", WRITER, str(ring.fd), str(n), mode, str(size)],
        pass_fds=(ring.fd,),
        cwd=ROOT,
        env=env,
    )


def read_while_writing(ring: BroadcastRing, proc: subprocess.Popen, check) -> object:
    """Poll a reader (started at record 0) until the writer has exited and all is read."""
    reader = ring.reader()
    assert reader.next == 0
    end = time.monotonic() + 15
    while True:
        done = proc.poll() is not None
        for record in reader.poll():
            check(record)
        if done and reader.next >= ring.written:
            break
        assert time.monotonic() < end, "the writer process did not finish in time"
    assert proc.returncode == 0
    return reader


# --------------------------------------------------------------------------- BroadcastRing
def test_ring_round_trip_to_two_independent_readers():
    ring = BroadcastRing.create(slots=64, payload=8)
    other = ring_view(ring)
    try:
        first, second = ring.reader(), other.reader()
        capacity = 8 * ring.payload_floats
        big = bytes(range(256)) * 2  # 512 bytes: spans 8 slots of 64 bytes
        assert len(big) > 4 * capacity
        written: list[np.ndarray | bytes] = [
            np.array([1.5]),
            b"",
            np.arange(8, dtype=np.float64) * -0.25,
            b"a",
            big,
            np.array([]),
            bytes(capacity),  # exactly one slot
            np.array([np.inf, -0.0, 1e-300]),
            b"\x00tail\xff",
        ]
        for item in written:
            if isinstance(item, bytes):
                assert ring.put_event(item)
            else:
                ring.put_row(item)
        for reader in (first, second):
            records = drain(reader)
            assert len(records) == len(written)
            assert [r.index for r in records] == sorted({r.index for r in records})
            for record, item in zip(records, written, strict=True):
                if isinstance(item, bytes):
                    assert record.row is None
                    assert record.data == item
                else:
                    assert record.data is None
                    assert record.row.dtype == np.float64
                    np.testing.assert_array_equal(record.row, item, strict=True)
            assert reader.lost == 0
        assert records[-1].index == ring.written - 1
        # an event larger than half the ring is refused and writes nothing
        before = ring.written
        assert not ring.put_event(bytes(capacity * 33))
        assert ring.written == before
        assert drain(first) == [] and first.lost == 0
    finally:
        other.close()
        ring.close()


def test_reader_a_ring_behind_counts_losses_and_resumes_with_newest():
    slots, total = 8, 100
    ring = BroadcastRing.create(slots=slots, payload=4)
    try:
        reader = ring.reader()
        for k in range(total):  # nobody reads: the writer must not wait
            ring.put_row(np.full(1 + k % 4, float(k)))
        assert ring.written == total
        records = drain(reader)
        got = [r.index for r in records]
        assert slots - 1 <= len(records) <= slots
        assert got == list(range(total - len(records), total))  # the newest, in order
        assert reader.lost == total - len(records)
        for r in records:
            np.testing.assert_array_equal(r.row, np.full(1 + r.index % 4, float(r.index)))
        # it then keeps up without further loss
        for k in range(total, total + 5):
            ring.put_row(np.full(2, float(k)))
        more = drain(reader)
        assert [r.index for r in more] == list(range(total, total + 5))
        assert all(np.array_equal(r.row, np.full(2, float(r.index))) for r in more)
        assert reader.lost == total - len(records)
        # a second lap, of a different length
        for k in range(total + 5, total + 5 + 3 * slots + 3):
            ring.put_row(np.full(3, float(k)))
        late = drain(reader)
        assert late and late[-1].index == ring.written - 1
        assert all(np.array_equal(r.row, np.full(3, float(r.index))) for r in late)
        assert reader.lost + len(records) + len(more) + len(late) == ring.written
        # a reader started from the oldest record still held sees the same window
        oldest = drain(ring.reader(from_start=True))
        assert [r.index for r in oldest] == [r.index for r in late]
    finally:
        ring.close()


def test_no_torn_rows_while_another_process_writes():
    total = 200_000
    ring = BroadcastRing.create(slots=8, payload=256)
    try:
        seen: list[int] = []
        bad: list[int] = []

        def check(record: Record) -> None:
            seen.append(record.index)
            row = record.row
            if row is None or row.size != 256 or not np.all(row == float(record.index)):
                bad.append(record.index)

        proc = spawn_writer(ring, total, "rows")
        reader = read_while_writing(ring, proc, check)
        assert ring.written == total
        assert bad == []
        assert seen, "no record was read while the writer ran"
        assert seen == sorted(set(seen))
        assert reader.lost + len(seen) == total
    finally:
        ring.close()


def test_event_overwritten_while_reassembled_is_dropped():
    # 32-byte slots, an 80-byte event spans three of the eight slots (indices 0..2)
    ring = BroadcastRing.create(slots=8, payload=4)
    try:
        event = bytes(range(80))
        reader = ring.reader()
        assert ring.put_event(event)
        assert list(reader.poll(limit=1)) == []  # first part taken, reassembly under way
        for k in range(3, 9):  # six rows: the writer laps the reader inside the event
            ring.put_row(np.full(2, float(k)))
        records = drain(reader)
        delivered = [r.data for r in records if r.data is not None]
        assert delivered == [], f"a partial event was delivered: {delivered!r}"
        assert reader.lost >= 1
        assert [r.index for r in records] == list(range(3, 9))
    finally:
        ring.close()


def test_reader_resuming_inside_an_event_does_not_deliver_its_tail():
    ring = BroadcastRing.create(slots=8, payload=4)
    try:
        event = bytes(range(80))  # three slots: indices 0..2
        reader = ring.reader()
        assert ring.put_event(event)
        for k in range(3, 9):
            ring.put_row(np.full(2, float(k)))  # written = 9: slot of index 0 is reused
        records = drain(reader)
        assert all(r.data is None or r.data == event for r in records), [r.data for r in records]
        assert [r.index for r in records if r.row is not None] == list(range(3, 9))
        assert reader.lost >= 1
    finally:
        ring.close()


def test_no_corrupt_events_while_another_process_writes():
    size, total = 600, 30_000  # 256-byte slots: each event spans three slots
    ring = BroadcastRing.create(slots=8, payload=32)
    try:
        good: list[int] = []
        bad: list[tuple[int, int]] = []

        def check(record: Record) -> None:
            k, part = divmod(record.index - 2, 3)
            if part == 0 and record.data == event_payload(k, size):
                good.append(k)
            else:
                bad.append((record.index, len(record.data or b"")))

        proc = spawn_writer(ring, total, "events", size)
        read_while_writing(ring, proc, check)
        assert ring.written == 3 * total
        assert bad == [], f"{len(bad)} corrupt events (index, length), first: {bad[:5]}"
        assert good, "no event was read while the writer ran"
    finally:
        ring.close()


# --------------------------------------------------------------------------- ByteQueue
@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(st.binary(max_size=140), st.none()), max_size=80))
def test_queue_matches_a_model_across_wraparounds(ops):
    queue = ByteQueue.create(256)
    try:
        assert queue.max_message == 128
        model: deque[bytes] = deque()
        used = 0
        for op in [*ops, None]:
            if op is None:
                got = queue.get_all()
                assert got == list(model)
                model.clear()
                used = 0
            else:
                fits = len(op) <= queue.max_message and used + 4 + len(op) <= 256
                assert queue.put(op) is fits
                if fits:
                    model.append(op)
                    used += 4 + len(op)
            assert queue.pending == used
    finally:
        queue.close()


def test_queue_many_wraparounds_full_and_oversized():
    queue = ByteQueue.create(256)
    try:
        rng = np.random.default_rng(7)
        sent = 0
        for round_ in range(200):
            batch = [rng.bytes(int(n)) for n in rng.integers(0, 60, size=3)]
            for message in batch:
                assert queue.put(message)
            assert queue.get_all() == batch
            sent += sum(4 + len(m) for m in batch)
            assert queue.pending == 0, round_
        assert sent > 40 * queue.capacity  # the data region wrapped many times
        # full: refused at once, nothing lost, usable again once drained
        accepted = []
        while queue.put(bytes([len(accepted)]) * 30):
            accepted.append(bytes([len(accepted)]) * 30)
        assert len(accepted) == 256 // 34
        assert not queue.put(b"x" * 30)
        assert queue.get_all() == accepted
        assert queue.put(b"after full") and queue.get_all() == [b"after full"]
        # over max_message: refused even when empty; max_message itself is accepted
        assert not queue.put(bytes(queue.max_message + 1))
        assert queue.pending == 0
        assert queue.put(bytes(queue.max_message))
        assert queue.get_all() == [bytes(queue.max_message)]
        # get_all honours its limit and keeps the rest
        for k in range(5):
            assert queue.put(bytes([k]))
        assert queue.get_all(limit=2) == [b"\x00", b"\x01"]
        assert queue.get_all() == [b"\x02", b"\x03", b"\x04"]
    finally:
        queue.close()


def _corrupt_counters(queue: ByteQueue, written: int, read: int) -> None:
    view = np.frombuffer(queue.segment.map, dtype=np.int64, count=2)
    view[0], view[1] = written, read
    del view


def _corrupt_prefix(queue: ByteQueue, value: int) -> None:
    """Overwrite the length prefix of the oldest pending message."""
    head = np.frombuffer(queue.segment.map, dtype=np.int64, count=2)
    read = int(head[1])
    del head
    data = np.frombuffer(queue.segment.map, dtype=np.uint8, offset=ByteQueue.HEAD)
    for i, byte in enumerate(value.to_bytes(4, "little")):
        data[(read + i) % queue.capacity] = byte
    del data


@pytest.mark.parametrize(
    "corrupt",
    [
        pytest.param(lambda q: _corrupt_counters(q, 40, 1000), id="read-after-written"),
        pytest.param(lambda q: _corrupt_counters(q, 5000, 100), id="more-than-capacity"),
        pytest.param(lambda q: _corrupt_counters(q, -7, -300), id="negative"),
        pytest.param(lambda q: _corrupt_counters(q, 2**62, 2**62 - 10), id="huge"),
        pytest.param(lambda q: _corrupt_prefix(q, 100), id="prefix-beyond-data"),
        pytest.param(lambda q: _corrupt_prefix(q, 2**32 - 1), id="prefix-huge"),
        pytest.param(lambda q: _corrupt_prefix(q, 0), id="prefix-zero"),
    ],
)
def test_queue_survives_a_corrupt_header(corrupt):
    queue = ByteQueue.create(256)
    try:
        for _ in range(5):  # move off position 0 so the data wraps
            assert queue.put(bytes(50))
            assert queue.get_all() == [bytes(50)]
        sent = [b"first message", b"second"]
        for message in sent:
            assert queue.put(message)
        corrupt(queue)
        with deadline(5):
            got = queue.get_all()
        assert isinstance(got, list)
        assert all(m in sent or m == b"" for m in got)  # no invented payloads
        assert 0 <= queue.pending <= queue.capacity
        with deadline(5):
            queue.get_all()
        # usable again: new messages come back exactly
        for round_ in range(20):
            fresh = [f"fresh {round_} {i}".encode() * (1 + i) for i in range(3)]
            for message in fresh:
                assert queue.put(message), round_
            with deadline(5):
                assert queue.get_all() == fresh
    finally:
        queue.close()


# --------------------------------------------------------------------------- /dev/shm
def test_nothing_is_named_in_dev_shm():
    before = set(os.listdir("/dev/shm"))
    ring = BroadcastRing.create(slots=16, payload=32)
    queue = ByteQueue.create(4096)
    view = ring_view(ring)
    queue_view = ByteQueue(Segment.from_fd(os.dup(queue.fd)))
    fds = [ring.fd, queue.fd, view.fd, queue_view.fd]
    for fd in fds:
        assert os.readlink(f"/proc/self/fd/{fd}").startswith("/memfd:")
    ring.put_row(np.ones(32))
    assert ring.put_event(b"event")
    assert queue.put(b"command")
    assert [r.index for r in drain(view.reader(from_start=True))] == [0, 1]
    assert queue_view.get_all() == [b"command"]
    assert set(os.listdir("/dev/shm")) == before
    for channel in (view, queue_view, ring, queue):
        channel.close()
    for fd in fds:
        with pytest.raises(OSError):
            os.fstat(fd)
    assert set(os.listdir("/dev/shm")) == before
