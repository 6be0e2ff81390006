"""The writer process: ring -> messages -> rosbag2 (MCAP or sqlite3) with rosbags.

Started by :class:`~cartesio_cli.record.recorder.Recorder` as
``python -m cartesio_cli.record.writer``; it reads one JSON line of configuration from
stdin, answers ``ready``, then turns ring records into messages until it reads ``close``
or stdin reaches EOF (the recording process died: the bag is finished all the same).
Chunks are closed and flushed to the OS every ``flush_interval`` seconds, so a bag cut by
``kill -9`` of this process too loses at most that much (see :func:`~.bag.recover`).
It ignores SIGINT and SIGTERM: the recording process decides when to stop.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import select
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from cartesio_cli.record import msgs, topics
from cartesio_cli.record.cdr import CdrTemplate, stamps
from cartesio_cli.record.layout import Layout
from cartesio_cli.record.metadata_yaml import write_metadata_yaml
from cartesio_cli.record.ring import EVENT_END, ROW, Ring
from cartesio_cli.robot.tf_tree import LinkTree

BATCH = 256
POLL = 0.05  # seconds between looks at the ring when it is not full (batches amortise)


def _link_tree(model_text: str | None) -> LinkTree | None:
    """The robot's link tree from the recorder's serialized Pinocchio model (for /tf)."""
    if not model_text:
        return None
    import pinocchio as pin

    model = pin.Model()
    model.loadFromString(model_text)
    return LinkTree(model)


class BagWriter:
    """Owns the rosbags writer, the topic plans and the string table."""

    def __init__(self, config: dict[str, Any]) -> None:
        self.path = Path(config["path"])
        self.storage = str(config.get("storage", "mcap"))
        self.tf_every = int(config.get("tf_every", 10))
        self.flush_interval = float(config.get("flush_interval", 0.5))
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(self.path, version=9, storage_plugin=plugin)
        if self.storage == "mcap" and config.get("compression", True):
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.set_custom_data("cartesio.state", "recording")
        for key, value in summary(config["metadata"]).items():
            self.writer.set_custom_data(key, value)
        self.writer.open()
        self._lock = _lock_file(Path(self.writer.storage.path))  # type: ignore[union-attr]
        self.connections: dict[str, Connection] = {}
        self.strings: dict[int, str] = {}
        self.plans: list[topics.TopicPlan] = []
        self.layout: Layout | None = None
        self.rows = 0
        self.events = 0
        self.messages = 0
        self._last_flush = time.monotonic()
        self._event_buf = bytearray()
        self.tree = _link_tree(config.get("model"))
        self._connect(topics.METADATA, msgs.STRING)
        self._connect(topics.COMMANDS, msgs.COMMAND)
        self._connect(topics.TRANSITIONS, msgs.BEHAVIOR_TRANSITION)
        self.set_layout(Layout.from_dict(config["layout"]))
        self._write(topics.METADATA, 0, _string_message(json.dumps(config["metadata"])))
        if config.get("description"):
            self._connect(topics.ROBOT_DESCRIPTION, msgs.STRING)
            self._write(topics.ROBOT_DESCRIPTION, 0, _string_message(config["description"]))
        if self.tree is not None and self.tree.static:
            self._connect(topics.TF_STATIC, msgs.TF_MESSAGE)
            self._write(topics.TF_STATIC, 0, topics.static_tf_message(self.tree))
        self.flush()

    # ------------------------------------------------------------------ connections
    def _connect(self, topic: str, msgtype: str) -> Connection:
        conn = self.connections.get(topic)
        if conn is None:
            text, digest = msgs.definition(msgtype)
            conn = self.writer.add_connection(topic, msgtype, msgdef=text, rihs01=digest)
            self.connections[topic] = conn
            self._write_metadata_yaml()  # a recovered bag finds every topic's hash there
        return conn

    def set_layout(self, layout: Layout) -> None:
        """Switch to a (new) row layout: its topics get connections on first use."""
        self.layout = layout
        self.plans = topics.plans_for(layout, self.tf_every, self.tree)
        for plan in self.plans:
            self._connect(plan.topic, plan.msgtype)

    def _write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self.writer.write(self.connections[topic], stamp_ns, data)
        self.messages += 1

    # ------------------------------------------------------------------ records
    def rows_batch(self, rows: np.ndarray) -> None:
        """Messages for a batch of rows of the current layout."""
        stamps_ns = np.round(rows[:, 1] * 1e9).astype(np.int64)
        for plan in self.plans:
            conn = self.connections[plan.topic]
            for indices, data in plan.serialize(rows, self.strings):
                self.write_many(conn, stamps_ns[indices], data)
        self.rows += rows.shape[0]

    def write_many(self, conn: Connection, stamps: np.ndarray, data: np.ndarray) -> None:
        """Write ``len(stamps)`` messages of one size on one connection.

        MCAP: the message records go into rosbags' open chunk in one block (its message index
        and statistics updated as rosbags' own ``write`` does); sqlite3: one by one.
        """
        storage: Any = self.writer.storage
        count, size = data.shape
        self.messages += count
        if self.storage != "mcap" or not hasattr(storage, "chunk"):
            for stamp, message in zip(stamps.tolist(), data, strict=True):
                self.writer.write(conn, int(stamp), message.tobytes())
            return
        records = np.empty((count, 31 + size), dtype=np.uint8)
        records[:, 0] = 0x05  # MCAP Message: op, length, channel, sequence, log/publish time
        records[:, 1:9] = np.full((count, 1), 22 + size, "<u8").view(np.uint8)
        records[:, 9:11] = np.full((count, 1), conn.id, "<u2").view(np.uint8)
        records[:, 11:15] = 0
        times = np.ascontiguousarray(stamps, dtype="<u8").reshape(count, 1).view(np.uint8)
        records[:, 15:23] = times
        records[:, 23:31] = times
        records[:, 31:] = data
        chunk = storage.chunk
        start = chunk.bio.tell()
        chunk.bio.write(records.data)
        offsets = start + np.arange(count, dtype=np.int64) * (31 + size)
        stamp_list = stamps.tolist()
        chunk.msgs[conn.id].extend(zip(stamp_list, offsets.tolist(), strict=True))
        first, last = min(stamp_list), max(stamp_list)
        chunk.message_start_time = min(chunk.message_start_time, first)
        chunk.message_end_time = max(chunk.message_end_time, last)
        storage.message_start_time = min(storage.message_start_time, first)
        storage.message_end_time = max(storage.message_end_time, last)
        storage.channel_stats[conn.id] += count
        self.writer.counts[conn.id] += count
        self.writer.min_timestamp = min(self.writer.min_timestamp, first)
        self.writer.max_timestamp = max(self.writer.max_timestamp, last)
        if chunk.bio.tell() > 2**20:
            storage.close_chunk()

    def event(self, payload: bytes) -> None:
        """One event (JSON)."""
        self.events += 1
        event = json.loads(payload)
        kind = event["type"]
        if kind == "strings":
            self.strings.update({int(k): str(v) for k, v in event["codes"].items()})
        elif kind == "layout":
            self.set_layout(Layout.from_dict(event["layout"]))
        elif kind == "command":
            self._write(topics.COMMANDS, _ns(event["time"]), _command_message(event))
        elif kind == "transition":
            self._write(topics.TRANSITIONS, _ns(event["time"]), _transition_message(event))

    def drain(self, ring: Ring, limit: int = BATCH) -> int:
        """Process up to ``limit`` ring records; the number processed."""
        start = ring.read
        end = min(ring.written, start + limit)
        width = self.layout.width if self.layout is not None else 0
        batch: list[np.ndarray] = []
        for index in range(start, end):
            slot = ring.slot(index)
            kind = slot[0]
            if kind == ROW:
                batch.append(slot[2 : 2 + width].copy())
                continue
            if batch:
                self.rows_batch(np.stack(batch))
                batch = []
            length = int(slot[1])
            self._event_buf += slot[2:].view(np.uint8)[:length].tobytes()
            if kind == EVENT_END:
                payload, self._event_buf = bytes(self._event_buf), bytearray()
                self.event(payload)
                width = self.layout.width if self.layout is not None else 0
        if batch:
            self.rows_batch(np.stack(batch))
        ring.release(end)
        return end - start

    # ------------------------------------------------------------------ files
    def flush(self) -> None:
        """Close the open chunk (MCAP) or commit (sqlite3), and push it to the OS."""
        storage: Any = self.writer.storage
        if self.storage == "mcap":
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> None:
        """Flush if ``flush_interval`` has passed."""
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def _write_metadata_yaml(self) -> None:
        write_metadata_yaml(self.writer)

    def close(self, stats: dict[str, Any]) -> None:
        """Finish the bag (index, summary, metadata.yaml)."""
        self.writer.set_custom_data("cartesio.state", "closed")
        self.writer.set_custom_data("cartesio.stats", json.dumps(stats))
        self.writer.close()
        self._lock.close()


def summary(meta: dict[str, Any]) -> dict[str, str]:
    """Plain one-line ``custom_data`` entries (the full metadata is ``/cartesio/metadata``)."""
    robot, stack = meta.get("robot", {}), meta.get("stack", {})
    entries = {
        "cartesio.robot": robot.get("repo_path") or robot.get("path") or robot.get("name", ""),
        "cartesio.stack": stack.get("repo_path") or stack.get("path") or "",
        "cartesio.controller": meta.get("controller", ""),
        "cartesio.backend": meta.get("backend", ""),
        "cartesio.rate": f"{meta.get('rate', 0):g}",
        "cartesio.git": meta.get("git", {}).get("revision", ""),
        "cartesio.version": meta.get("versions", {}).get("cartesio-cli", ""),
    }
    return {k: str(v) for k, v in entries.items()}


def _lock_file(path: Path) -> Any:
    """Hold an exclusive ``flock`` on the data file while writing (readers check it)."""
    handle = path.open("rb")
    fcntl.flock(handle, fcntl.LOCK_EX)
    return handle


def _ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


def _string_message(text: str) -> bytes:
    t = CdrTemplate()
    t.string(text)
    return bytes(t.buf)


def _stamp(t: CdrTemplate, seconds: float) -> None:
    s = stamps(np.array([seconds]))
    t.i32(value=int(s["stamp.sec"][0]))
    t.u32(value=int(s["stamp.nanosec"][0]))


def _command_message(event: dict[str, Any]) -> bytes:
    t = CdrTemplate()
    _stamp(t, event["time"])
    t.u64(value=int(event["tick"]))
    for key in ("source", "task", "method", "json", "error"):
        t.string(str(event.get(key) or ""))
    return bytes(t.buf)


def _transition_message(event: dict[str, Any]) -> bytes:
    t = CdrTemplate()
    _stamp(t, event["time"])
    for key in ("machine", "source", "target", "event"):
        t.string(str(event.get(key) or ""))
    return bytes(t.buf)


class _Stdin:
    """Unbuffered line reader on fd 0 (``select`` must see every byte)."""

    def __init__(self) -> None:
        self.buffer = b""
        self.eof = False

    def line(self, timeout: float | None) -> str | None:
        """The next line; ``None`` on timeout; ``""`` at EOF."""
        while b"\n" not in self.buffer:
            if self.eof:
                return ""
            ready, _, _ = select.select([0], [], [], timeout)
            if not ready:
                return None
            chunk = os.read(0, 65536)
            if not chunk:
                self.eof = True
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def says_stop(self, timeout: float) -> bool:
        """Whether the recording process asked to close (or died)."""
        line = self.line(timeout)
        return line is not None and (line == "" or line.strip() == "close")


def lower_priority(nice: int) -> None:
    """Yield the CPU to the control loop (real-time recordings): raise our niceness."""
    if nice > 0:
        with contextlib.suppress(OSError):
            os.nice(nice)


def main() -> None:
    """Entry point of the writer process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    stdin = _Stdin()
    config = json.loads(stdin.line(None) or "{}")
    lower_priority(int(config.get("nice", 0)))
    ring = Ring.attach(int(config["ring_fd"]))
    bag = BagWriter(config)
    print("ready", flush=True)
    stopping = False
    while True:
        processed = bag.drain(ring)
        bag.maybe_flush()
        if processed == BATCH:
            continue  # behind: keep going
        if stopping:
            if processed == 0:
                break
            continue
        # Let records pile up a little: per-batch costs are what matter, not latency.
        stopping = stdin.says_stop(POLL)
    stats = {
        "rows": bag.rows,
        "events": bag.events,
        "messages": bag.messages,
        "dropped": ring.dropped,
        "ring_records": ring.written,
    }
    bag.close(stats)
    print(json.dumps(stats), flush=True)


if __name__ == "__main__":
    main()
