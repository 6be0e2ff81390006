"""One worker thread that sends the page's commands, in order, keeping only the latest.

A dragged marker or slider fires many updates per second from viser's thread pool, where
they may run out of order. The page posts each as a keyed closure instead; the worker sends
the newest one per key (a newer drag replaces an unsent older one), so the controller sees
the final pose last and the page never blocks on it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from cartesio_cli.errors import CartesioError


class Sender:
    """Coalesces and sends commands from a daemon thread; errors go to ``on_error``."""

    def __init__(self, on_error: Callable[[str], None]) -> None:
        self._on_error = on_error
        self._pending: dict[str, Callable[[], object]] = {}
        self._cond = threading.Condition()
        self._closed = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name="cartesio-web-sender", daemon=True)
        self._thread.start()

    def post(self, key: str, send: Callable[[], object]) -> None:
        """Queue ``send``, replacing an unsent command with the same ``key``."""
        with self._cond:
            self._pending.pop(key, None)  # re-insert: keeps arrival order across keys
            self._pending[key] = send
            self._cond.notify()

    def flush(self, timeout: float = 2.0) -> bool:
        """Wait until everything posted so far was sent (True) or ``timeout`` passes."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._pending and not self._busy, timeout)

    def close(self) -> None:
        """Stop the worker (unsent commands are dropped)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(2.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending or self._closed)
                if self._closed:
                    return
                key = next(iter(self._pending))
                send = self._pending.pop(key)
                self._busy = True
            try:
                send()
            except CartesioError as exc:
                self._on_error(exc.format())
            except Exception as exc:  # a page bug must not kill the sender
                self._on_error(f"internal error: {type(exc).__name__}: {exc}")
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
