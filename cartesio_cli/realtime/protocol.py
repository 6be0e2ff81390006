"""How clients find and join a control process, and what flows on its channels.

A control process named ``NAME`` listens on the abstract Unix socket ``@cartesio-core/NAME``
(Linux: no file is created, none can be left behind). A client connects and sends a *hello*
with the file descriptor of its command :class:`~cartesio_cli.realtime.shm.ByteQueue`; the
process answers with a *welcome* — its description and the current snapshot layout — and the
descriptor of its :class:`~cartesio_cli.realtime.shm.BroadcastRing`. The socket then stays
open and carries nothing: each side learns that the other died when it closes.

On the ring, rows are snapshots (:class:`~cartesio_cli.record.layout.RowEncoder`) and events
are JSON objects with a type ``t``: ``layout`` (a new row layout), ``string`` (a new string
code), ``reply`` (a command's outcome, for one client), ``bye`` (the loop stopped cleanly).
Commands in the queue are JSON objects ``{"id", "method", "task", "args", "source"}``.

The status words of the ring (:data:`STATUS`) are counters the loop updates every tick.
"""

from __future__ import annotations

import array
import contextlib
import json
import os
import socket
from typing import Any

ADDRESS_PREFIX = "cartesio-core/"
MAX_HANDSHAKE = 1 << 22  # bytes of one hello/welcome message
HANDSHAKE_TIMEOUT = 5.0  # s

#: Index of each status word in :attr:`BroadcastRing.status`.
STATUS = {
    "ticks": 0,
    "overruns": 1,
    "faults": 2,
    "position_violations": 3,
    "velocity_violations": 4,
    "beat_ns": 5,  # time.monotonic_ns() at the start of the last tick
    "pid": 6,
    "stopped": 7,  # 1 once the loop has stopped cleanly
    "rejected": 8,  # commands refused (malformed, unknown, queue full...)
    "clients": 9,
}


def address(name: str) -> str:
    """The abstract socket address of the control process ``name``."""
    if not name or len(name) > 80 or not name.isprintable() or "/" in name:
        raise ValueError(f"a control process name must be 1-80 printable characters, not {name!r}")
    return "\0" + ADDRESS_PREFIX + name


def send(sock: socket.socket, message: dict[str, Any], fds: tuple[int, ...] = ()) -> None:
    """Send one JSON message (and file descriptors) on a SOCK_SEQPACKET socket."""
    data = json.dumps(message, separators=(",", ":")).encode()
    if len(data) > MAX_HANDSHAKE:
        raise ValueError(f"a handshake message of {len(data)} bytes is too large")
    socket.send_fds(sock, [data], list(fds))


def receive(sock: socket.socket, max_fds: int = 1) -> tuple[dict[str, Any], list[int]]:
    """One JSON message and the descriptors that came with it (``ValueError`` if malformed)."""
    data, fds, _flags, _addr = socket.recv_fds(sock, MAX_HANDSHAKE, max_fds)
    if not data:
        _close_all(fds)
        raise ConnectionError("the other side closed the connection")
    try:
        message = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        _close_all(fds)
        raise ValueError("a handshake message is not JSON") from None
    if not isinstance(message, dict):
        _close_all(fds)
        raise ValueError("a handshake message is not a JSON object")
    return message, fds


def _close_all(fds: list[int] | array.array[int]) -> None:
    for fd in fds:
        with contextlib.suppress(OSError):
            os.close(fd)


def event(kind: str, **fields: Any) -> bytes:
    """A ring event of type ``kind``."""
    return json.dumps({"t": kind, **fields}, separators=(",", ":")).encode()
