"""The web page of ``bench_ros.py``'s ``web`` scenario, in a process of its own.

    .venv/bin/python bench/web_peer.py NAME

Serves the 3-D page of the running control process ``NAME`` the way ``cartesio run --web``
does (:func:`~cartesio_cli.viz.start_web` on a :func:`~cartesio_cli.client.connection.core_link`),
on a free port. Prints ``url: URL`` once serving, then ``connected: W x H`` once a browser is
on the page and has sent its camera (its canvas size: the page's script really ran), or exits
with code 1 if none did within :data:`CONNECT_TIMEOUT`. From then on it counts the page's
browser connections every :data:`SAMPLE_PERIOD` and, on SIGINT, prints them as one JSON line.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CONNECT_TIMEOUT = 90.0  # s: a software-rendered (SwiftShader) page on a loaded 2-core VM
SAMPLE_PERIOD = 0.2  # s
STOP = threading.Event()


def camera_size(server: Any) -> tuple[int, int] | None:
    """The canvas size the first connected browser reported, or None (none yet)."""
    for client in list(server.get_clients().values()):
        try:
            camera = client.camera
        except AssertionError:  # viser: no camera message from this browser yet
            continue
        if camera.image_height > 0:
            return int(camera.image_width), int(camera.image_height)
    return None


def serve(name: str) -> int:
    """Serve the page of control process ``name`` until SIGINT; the exit code."""
    from cartesio_cli.client.connection import core_link
    from cartesio_cli.viz import start_web

    with core_link(name) as link:
        page = start_web(link, "127.0.0.1", 0)
        try:
            print(f"url: {page.url}", flush=True)
            deadline = time.monotonic() + CONNECT_TIMEOUT
            while (size := camera_size(page.server)) is None:
                if time.monotonic() > deadline or STOP.wait(SAMPLE_PERIOD):
                    print(f"error: no browser on {page.url}", flush=True)
                    return 1
            print(f"connected: {size[0]} x {size[1]}", flush=True)
            counts, start = [], time.monotonic()
            while not STOP.wait(SAMPLE_PERIOD):
                counts.append(len(page.server.get_clients()))
            report = {
                "url": page.url,
                "canvas": list(size),
                "seconds": round(time.monotonic() - start, 1),
                "samples": len(counts),
                "clients_min": min(counts, default=0),
                "clients_max": max(counts, default=0),
            }
            print(json.dumps(report), flush=True)
        finally:
            page.close()
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, lambda *_: STOP.set())
    sys.exit(serve(sys.argv[1]))
