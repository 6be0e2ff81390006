"""The floor of one ROS 2 hop on this host: ``bench_ros.py``'s machine baseline for latency.

    .venv/bin/python bench/dds_floor.py   # the echo side (bench_ros.py starts it)

Two fresh rclpy processes, each node on an ``EventsExecutor`` (as the bridge's reference
topics, node ``/cartesian_references``): :func:`floor` (in the bench process) publishes a
``geometry_msgs/PoseStamped`` ping (the probe's message; its sequence number in
``pose.position.x``) on ``/bench/ping`` at :data:`RATE`, the echo process (:func:`echo`)
republishes each at once on ``/bench/pong``, and the bench times the round trip with
``time.perf_counter`` (CLOCK_MONOTONIC, one process); one way is half of it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RATE = 200.0  # Hz
WARMUP = 20  # pongs discarded after discovery
PING, PONG = "/bench/ping", "/bench/pong"
STOP = threading.Event()  # the echo process ends on SIGINT


def echo(duration: float = 300.0) -> None:
    """Republish every ping as a pong until SIGINT (or ``duration`` s); print the count."""
    from geometry_msgs.msg import PoseStamped

    from cartesio_cli.ros.node import RosNode

    name = f"bench_echo_{os.getpid()}"
    with RosNode(name, events=True, start_parameter_services=False, enable_rosout=False) as ros:
        pong = ros.node.create_publisher(PoseStamped, PONG, 10)
        count = [0]

        def on_ping(msg: Any) -> None:
            pong.publish(msg)
            count[0] += 1

        ros.node.create_subscription(PoseStamped, PING, on_ping, 10)
        ros.start()
        STOP.wait(duration)
    print(json.dumps({"echoed": count[0]}), flush=True)


def floor(samples: int, env: dict[str, str]) -> dict[str, Any]:
    """``samples`` ping-pongs with a fresh echo process (environment ``env``), after discovery
    and :data:`WARMUP` pongs; round trip and one way (half of it) in ms."""
    from geometry_msgs.msg import PoseStamped

    from cartesio_cli.ros.conversions import stamp_now
    from cartesio_cli.ros.node import RosNode

    process = subprocess.Popen(
        [sys.executable, __file__], env=env, cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    name = f"bench_ping_{os.getpid()}"
    ros = RosNode(name, events=True, start_parameter_services=False, enable_rosout=False)
    try:
        total = WARMUP + samples
        sent = [0.0] * total
        received = [0.0] * total
        got = threading.Semaphore(0)

        def on_pong(msg: Any) -> None:
            now = time.perf_counter()
            seq = int(msg.pose.position.x)
            if 0 <= seq < total and not received[seq]:
                received[seq] = now
                got.release()

        ping = ros.node.create_publisher(PoseStamped, PING, 10)
        pong = ros.node.create_subscription(PoseStamped, PONG, on_pong, 10)
        ros.start()
        deadline = time.monotonic() + 30.0
        while ping.get_subscription_count() < 1 or pong.get_publisher_count() < 1:
            if time.monotonic() > deadline or process.poll() is not None:
                raise RuntimeError("the echo process never showed up")
            time.sleep(0.05)
        msg = PoseStamped()
        # One at a time, again until answered: matched here is not yet matched there (a
        # ping or pong sent before then is lost), the first round trips finish discovery.
        deadline = time.monotonic() + 30.0
        for seq in range(WARMUP):
            msg.pose.position.x = float(seq)
            while True:
                msg.header.stamp = stamp_now()
                ping.publish(msg)
                if got.acquire(timeout=0.2):
                    break
                if time.monotonic() > deadline:
                    raise RuntimeError("no pong from the echo process")
        period = 1.0 / RATE
        start = time.perf_counter()
        for i in range(samples):
            delay = start + i * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            seq = WARMUP + i
            msg.pose.position.x = float(seq)
            msg.header.stamp = stamp_now()
            sent[seq] = time.perf_counter()
            ping.publish(msg)
        time.sleep(0.5)  # the last pongs
    finally:
        ros.close()
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
        try:
            out, _ = process.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            out, _ = process.communicate()
    rtt = [r - s for s, r in zip(sent[WARMUP:], received[WARMUP:], strict=True) if r]
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return {
        "message": "geometry_msgs/PoseStamped",
        "rate_hz": RATE,
        "samples": len(rtt),
        "missed": samples - len(rtt),
        "round_trip_ms": _percentiles(rtt),
        "one_way_ms": _percentiles([t / 2 for t in rtt]),
        **(json.loads(lines[-1]) if lines else {}),
    }


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    import numpy as np

    ms = np.asarray(values) * 1e3
    return {
        "p50": round(float(np.percentile(ms, 50)), 4),
        "p99": round(float(np.percentile(ms, 99)), 4),
        "max": round(float(ms.max()), 4),
    }


if __name__ == "__main__":
    signal.signal(signal.SIGINT, lambda *_: STOP.set())
    echo()
