"""Snapshot transport between processes: cartesio's memfd ``BroadcastRing`` against iceoryx2.

The question (issue "one transport for all channels, chosen by measurement and written down"):
does the shared-memory ring cartesio uses (:mod:`cartesio_cli.realtime.shm`) cost more or less
than iceoryx2's zero-copy publish-subscribe, and which one meets "the writer never blocks,
readers never see a torn snapshot, nothing is left behind after ``kill -9``"?

Method. One writer process publishes a row of 504 float64 (a CENTAURO snapshot) at 1 kHz
for ``--seconds`` to one (then three) reader processes. Both transports get the same rows
and the same loops:

* writer: before each publish it fills ``row[1:]`` with the sequence number, then stamps
  ``row[0] = time.perf_counter()`` and publishes; the *writer cost* is the time of the publish
  call alone (ring: ``put_row``; iceoryx2: ``loan_uninit`` + copy + ``assume_init().send()``).
  Ticks are paced on absolute deadlines with ``time.sleep`` (no catch-up bursts);
* reader: busy-polls, sleeping 0.2 ms whenever nothing is available (ring: ``poll()``;
  iceoryx2: ``receive()`` until ``None``), copies each row out of shared memory, then computes
  the *latency* ``perf_counter() - row[0]`` (same host: both ends read CLOCK_MONOTONIC), checks
  that ``row[2:]`` all equal ``row[1]`` (a *torn* row fails this) and counts the sequence
  numbers it never saw (*lost*). The writer ends with an end marker carrying the count.

The ring is created by this (parent) process with ``BroadcastRing.create(4096, 504)`` — the
slot count cartesio's control process uses — and its memfd passed to the writer and the
readers (``pass_fds``); the parent closes its copy once they are started, so only they hold
it. iceoryx2 (``ServiceType.Ipc``, default config) gets a service of its own per run with
safe overflow on (the publisher overwrites a slow subscriber's oldest sample instead of
blocking) and a subscriber buffer of 256 samples.

Leftovers. ``os.listdir('/dev/shm')`` (and the files under iceoryx2's ``/tmp/iceoryx2``) is
taken before and after (a) the clean 1-reader run, (b) ``kill -9`` of the writer, of the
reader, and of both, 0.8 s into a 2 s run; the set difference is reported. For iceoryx2 a
fresh process then calls ``Node.try_cleanup_dead_nodes()`` and the difference is taken again.
Entries are classified by name (``iox2_*``: iceoryx2; ``*cartesio*``; anything else: other
processes on the machine — the lists are in the JSON).

The runs alternate transports (ring, iceoryx2, ring, iceoryx2) so that a change of machine
load hits both; ratios are iceoryx2 / ring from the same invocation. If ``iceoryx2`` is not
importable (``.venv/bin/pip install iceoryx2`` — a benchmark-only dependency) its rows are
skipped with a message.

Run:  .venv/bin/python bench/bench_ipc.py [--seconds 5] [--json out.json]
(about 50 s with the defaults).
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from cartesio_cli.realtime.shm import BroadcastRing, Segment

PAYLOAD = 504  # float64 words in a CENTAURO snapshot row
RING_SLOTS = 4096  # what cartesio_cli.control_process.core uses
IOX_BUFFER = 256  # samples a subscriber keeps before the oldest is overwritten
IDLE_SLEEP = 0.2e-3  # the reader's sleep when nothing is available (both transports)
IDLE_EXIT = 1.0  # a reader that has seen data and then nothing for this long stops
END = -1.0  # sequence number of the end marker (row[2] = rows published)
SHM = Path("/dev/shm")
IOX_ROOT = Path("/tmp/iceoryx2")
console = Console(width=140)


class Snapshot(ctypes.Structure):
    """iceoryx2 payload type: one snapshot row."""

    _fields_ = [("data", ctypes.c_double * PAYLOAD)]

    @staticmethod
    def type_name() -> str:
        return "cartesio_bench::Snapshot504"


def iceoryx2_available() -> str | None:
    """``None`` if iceoryx2 imports, else why not."""
    try:
        import iceoryx2  # noqa: F401
    except Exception as exc:  # ImportError, or a broken binary wheel
        return f"{type(exc).__name__}: {exc}"
    return None


# --------------------------------------------------------------------------- transports
class RingWriter:
    def __init__(self, fd: int) -> None:
        self.ring = BroadcastRing(Segment.from_fd(fd))

    def publish(self, row: np.ndarray) -> None:
        self.ring.put_row(row)

    def close(self) -> None:
        self.ring.close()


class RingReceiver:
    def __init__(self, fd: int) -> None:
        self.ring = BroadcastRing(Segment.from_fd(fd))
        self.cursor = self.ring.reader()

    def receive(self) -> list[np.ndarray]:
        return [r.row for r in self.cursor.poll() if r.row is not None]

    def close(self) -> None:
        self.ring.close()


def _iox_service(name: str) -> tuple[Any, Any]:
    import iceoryx2 as iox2

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(Snapshot)
        .enable_safe_overflow(True)
        .subscriber_max_buffer_size(IOX_BUFFER)
        .history_size(0)
        .max_subscribers(8)
        .max_publishers(1)
        .open_or_create()
    )
    return node, service


class IoxWriter:
    def __init__(self, name: str) -> None:
        self.node, self.service = _iox_service(name)
        self.publisher = self.service.publisher_builder().create()
        self.nbytes = ctypes.sizeof(Snapshot)

    def publish(self, row: np.ndarray) -> None:
        sample = self.publisher.loan_uninit()
        ctypes.memmove(sample.payload_ptr, row.ctypes.data, self.nbytes)
        sample.assume_init().send()

    def close(self) -> None:
        self.publisher.delete()
        del self.service, self.node


class IoxReceiver:
    def __init__(self, name: str) -> None:
        self.node, self.service = _iox_service(name)
        self.subscriber = self.service.subscriber_builder().buffer_size(IOX_BUFFER).create()
        self.nbytes = ctypes.sizeof(Snapshot)

    def receive(self) -> list[np.ndarray]:
        rows = []
        while (sample := self.subscriber.receive()) is not None:
            row = np.empty(PAYLOAD)
            ctypes.memmove(row.ctypes.data, sample.payload_ptr, self.nbytes)
            sample.delete()
            rows.append(row)
        return rows

    def close(self) -> None:
        self.subscriber.delete()
        del self.service, self.node


# --------------------------------------------------------------------------- child roles
def run_writer(args: argparse.Namespace) -> None:
    writer = RingWriter(args.fd) if args.transport == "ring" else IoxWriter(args.service)
    print("ready", flush=True)
    sys.stdin.readline()  # "go"
    period = 1.0 / args.rate
    row = np.zeros(PAYLOAD)
    costs = np.empty(args.count)
    clock = time.perf_counter
    start = deadline = clock()
    for i in range(args.count):
        delay = deadline - clock()
        if delay > 0:
            time.sleep(delay)
        elif delay < -period:
            deadline = clock()  # late by more than a tick: no catch-up burst
        deadline += period
        row[1:] = i
        t0 = clock()
        row[0] = t0
        writer.publish(row)
        costs[i] = clock() - t0
    elapsed = clock() - start
    for _ in range(3):  # the end marker, thrice in case one is lost
        time.sleep(5e-3)
        row[1], row[2:] = END, args.count
        row[0] = clock()
        writer.publish(row)
    writer.close()
    us = costs * 1e6
    print(
        json.dumps(
            {
                "count": args.count,
                "rate_hz": args.count / elapsed,
                "cost_us": summary(us),
            }
        ),
        flush=True,
    )


def run_reader(args: argparse.Namespace) -> None:
    reader = RingReceiver(args.fd) if args.transport == "ring" else IoxReceiver(args.service)
    print("ready", flush=True)
    clock = time.perf_counter
    latencies: list[float] = []
    seen: set[int] = set()
    torn = disorder = 0
    last_seq, expected = -1, None
    last_data = None
    hard_stop = clock() + args.deadline
    while expected is None and clock() < hard_stop:
        rows = reader.receive()
        if not rows:
            if last_data is not None and clock() - last_data > IDLE_EXIT:
                break  # the writer is gone
            time.sleep(IDLE_SLEEP)
            continue
        for row in rows:
            now = clock()
            seq = row[1]
            if seq == END:
                expected = int(row[2])
                break
            latencies.append(now - row[0])
            if not np.all(row[2:] == seq):
                torn += 1
            k = int(seq)
            disorder += k <= last_seq
            last_seq = k
            seen.add(k)
        last_data = clock()
    reader.close()
    total = expected if expected is not None else (max(seen) + 1 if seen else 0)
    print(
        json.dumps(
            {
                "received": len(seen),
                "lost": total - len(seen),
                "torn": torn,
                "out_of_order": disorder,
                "end_marker": expected is not None,
                "latency_us": (np.asarray(latencies) * 1e6).round(2).tolist(),
            }
        ),
        flush=True,
    )


def run_cleanup(args: argparse.Namespace) -> None:
    """A fresh iceoryx2 node removes what dead nodes left."""
    import iceoryx2 as iox2

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    node.try_cleanup_dead_nodes()
    del node


# --------------------------------------------------------------------------- parent side
def summary(values: Any) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "p50": float(np.percentile(v, 50)),
        "p99": float(np.percentile(v, 99)),
        "max": float(v.max()),
    }


def snapshot_shm() -> set[str]:
    """Names in /dev/shm, plus what is under iceoryx2's root (prefixed ``tmp:``)."""
    names = set(os.listdir(SHM))
    if IOX_ROOT.exists():
        names.add("tmp:.")
        names |= {
            f"tmp:{p.relative_to(IOX_ROOT)}{'/' if p.is_dir() else ''}" for p in IOX_ROOT.rglob("*")
        }
    return names


def classify(names: set[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {"iceoryx2": [], "iceoryx2_tmp": [], "cartesio": [], "other": []}
    for n in sorted(names):
        if n.startswith("tmp:"):
            out["iceoryx2_tmp"].append(n[4:])
        elif n.startswith("iox2_"):
            out["iceoryx2"].append(n)
        elif "cartesio" in n:
            out["cartesio"].append(n)
        else:
            out["other"].append(n)
    return out


class Run:
    """A writer and ``readers`` reader processes on one transport, started and awaited."""

    counter = 0

    def __init__(self, transport: str, readers: int, seconds: float, rate: float) -> None:
        Run.counter += 1
        self.transport = transport
        count = int(round(seconds * rate))
        base = [sys.executable, str(Path(__file__).resolve()), "--transport", transport]
        fds: list[int] = []
        ring = None
        if transport == "ring":
            ring = BroadcastRing.create(RING_SLOTS, PAYLOAD)
            os.set_inheritable(ring.fd, True)
            fds = [ring.fd]
            base += ["--fd", str(ring.fd)]
        else:
            base += ["--service", f"cartesio-bench/{os.getpid()}/{Run.counter}"]
        popen = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "text": True}
        self.writer = subprocess.Popen(
            [*base, "--role", "writer", "--count", str(count), "--rate", str(rate)],
            pass_fds=fds,
            **popen,
        )
        self._ready(self.writer)
        deadline = seconds + 10.0
        self.readers = [
            subprocess.Popen(
                [*base, "--role", "reader", "--deadline", str(deadline)], pass_fds=fds, **popen
            )
            for _ in range(readers)
        ]
        for r in self.readers:
            self._ready(r)
        if ring is not None:
            ring.close()  # only the writer and the readers hold the memfd from now on

    @staticmethod
    def _ready(proc: subprocess.Popen[str]) -> None:
        line = proc.stdout.readline() if proc.stdout else ""
        if line.strip() != "ready":
            proc.kill()
            raise SystemExit(f"a benchmark process did not start (said {line!r})")

    def go(self) -> None:
        assert self.writer.stdin is not None
        self.writer.stdin.write("go\n")
        self.writer.stdin.flush()

    def procs(self) -> list[subprocess.Popen[str]]:
        return [self.writer, *self.readers]

    def wait(self, timeout: float = 60.0) -> list[dict[str, Any] | None]:
        """Each process's result (``None`` for one that was killed or failed)."""
        results: list[dict[str, Any] | None] = []
        for p in self.procs():
            try:
                out, _ = p.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            lines = [x for x in out.splitlines() if x.startswith("{")]
            results.append(json.loads(lines[-1]) if p.returncode == 0 and lines else None)
        return results


def measure(transport: str, readers: int, seconds: float, rate: float) -> dict[str, Any]:
    before = snapshot_shm()
    run = Run(transport, readers, seconds, rate)
    run.go()
    time.sleep(seconds / 2)
    during = snapshot_shm() - before
    writer, *got = run.wait(timeout=seconds + 30)
    if writer is None or any(g is None for g in got):
        raise SystemExit(f"{transport} x{readers}: a process failed")
    after = snapshot_shm() - before
    latencies = np.concatenate([np.asarray(g["latency_us"]) for g in got if g])
    return {
        "transport": transport,
        "readers": readers,
        "rate_hz": writer["rate_hz"],
        "published": writer["count"],
        "writer_us": writer["cost_us"],
        "latency_us": summary(latencies),
        "lost": sum(g["lost"] for g in got if g),
        "torn": sum(g["torn"] for g in got if g),
        "out_of_order": sum(g["out_of_order"] for g in got if g),
        "shm_during_run": classify(during),
        "shm_after_clean_exit": classify(after),
    }


def kill_scenario(transport: str, victims: str) -> dict[str, Any]:
    """Leftovers after ``kill -9`` of the writer, the reader or both, 0.8 s into a run."""
    before = snapshot_shm()
    run = Run(transport, 1, 2.0, 1000.0)
    run.go()
    time.sleep(0.8)
    targets = {"writer": [run.writer], "reader": run.readers, "both": run.procs()}[victims]
    for p in targets:
        os.kill(p.pid, signal.SIGKILL)
    run.wait(timeout=20)
    left = snapshot_shm() - before
    result: dict[str, Any] = {"left": classify(left)}
    if transport == "iceoryx2":
        subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), "--role", "cleanup"],
            check=False,
            timeout=30,
        )
        result["left_after_cleanup"] = classify(snapshot_shm() - before)
    return result


def describe(c: dict[str, list[str]]) -> str:
    parts = []
    if c["iceoryx2"]:
        parts.append(f"{len(c['iceoryx2'])} iox2_* in /dev/shm")
    if c["iceoryx2_tmp"]:
        parts.append(f"{len(c['iceoryx2_tmp'])} in /tmp/iceoryx2")
    if c["cartesio"]:
        parts.append(f"{len(c['cartesio'])} cartesio*")
    text = ", ".join(parts) or "nothing"
    if c["other"]:
        text += f" (+{len(c['other'])} unrelated)"
    return text


def print_report(rows: list[dict[str, Any]], kills: dict[str, dict[str, Any]]) -> dict:
    t = Table(title="504 float64 at 1 kHz, writer process -> reader process(es)")
    for col in ("transport", "readers", "rate Hz"):
        t.add_column(col)
    for col in ("pub p50", "pub p99", "pub max", "lat p50", "lat p99", "lat max"):
        t.add_column(f"{col} µs", justify="right")
    for col in ("lost", "torn"):
        t.add_column(col, justify="right")
    for r in rows:
        w, lat = r["writer_us"], r["latency_us"]
        t.add_row(
            r["transport"],
            str(r["readers"]),
            f"{r['rate_hz']:.0f}",
            *(f"{w[k]:.1f}" for k in ("p50", "p99", "max")),
            *(f"{lat[k]:.1f}" for k in ("p50", "p99", "max")),
            str(r["lost"]),
            str(r["torn"]),
        )
    console.print(t)

    ratios: dict[str, dict[str, float]] = {}
    by = {(r["transport"], r["readers"]): r for r in rows}
    rt = Table(title="iceoryx2 / ring (same run)")
    rt.add_column("readers")
    for col in ("pub p50", "pub p99", "pub max", "lat p50", "lat p99", "lat max"):
        rt.add_column(col, justify="right")
    for n in sorted({r["readers"] for r in rows}):
        if ("iceoryx2", n) not in by or ("ring", n) not in by:
            continue
        a, b = by[("iceoryx2", n)], by[("ring", n)]
        ratio = {
            f"{m}_{k}": a[f"{m}_us"][k] / b[f"{m}_us"][k]
            for m in ("writer", "latency")
            for k in ("p50", "p99", "max")
        }
        ratios[f"readers_{n}"] = ratio
        rt.add_row(str(n), *(f"{v:.2f}" for v in ratio.values()))
    if ratios:
        console.print(rt)

    st = Table(title="left behind (set difference of /dev/shm; iceoryx2 also /tmp/iceoryx2)")
    st.add_column("transport")
    st.add_column("during run")
    st.add_column("clean exit")
    for v in ("writer", "reader", "both"):
        st.add_column(f"kill -9 {v}")
    st.add_column("after cleanup (kill both)")
    for r in rows:
        if r["readers"] != 1:
            continue
        k = kills.get(r["transport"], {})
        cleanup = k.get("both", {}).get("left_after_cleanup")
        st.add_row(
            r["transport"],
            describe(r["shm_during_run"]),
            describe(r["shm_after_clean_exit"]),
            *(describe(k[v]["left"]) if v in k else "-" for v in ("writer", "reader", "both")),
            describe(cleanup) if cleanup is not None else "-",
        )
    console.print(st)
    return ratios


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=5.0, help="length of each timed run")
    p.add_argument("--rate", type=float, default=1000.0, help="publish rate (Hz)")
    p.add_argument("--json", type=Path, help="write the figures here")
    p.add_argument("--no-kill", action="store_true", help="skip the kill -9 scenarios")
    # internal: the child processes
    hidden = argparse.SUPPRESS
    p.add_argument("--role", choices=["writer", "reader", "cleanup"], help=hidden)
    p.add_argument("--transport", choices=["ring", "iceoryx2"], help=hidden)
    p.add_argument("--fd", type=int, help=hidden)
    p.add_argument("--service", help=hidden)
    p.add_argument("--count", type=int, help=hidden)
    p.add_argument("--deadline", type=float, default=30.0, help=hidden)
    args = p.parse_args()
    if args.role == "writer":
        return run_writer(args)
    if args.role == "reader":
        return run_reader(args)
    if args.role == "cleanup":
        return run_cleanup(args)

    transports = ["ring", "iceoryx2"]
    missing = iceoryx2_available()
    if missing is not None:
        console.print(
            f"[yellow]iceoryx2 is not importable ({missing}); its rows are skipped. "
            "Install it for the benchmark only: .venv/bin/pip install iceoryx2[/]"
        )
        transports = ["ring"]
    else:
        console.print(f"iceoryx2 {importlib.metadata.version('iceoryx2')}")

    present = sorted(n for n in os.listdir(SHM) if n.startswith("iox2_"))
    if present or IOX_ROOT.exists():
        console.print(
            f"already there before this run (left by an earlier iceoryx2 use): "
            f"{', '.join(present) or 'no iox2_* in /dev/shm'}"
            f"{'; ' + str(IOX_ROOT) + '/' if IOX_ROOT.exists() else ''}"
        )
    rows = []
    for readers in (1, 3):
        for tr in transports:
            console.print(f"{tr}: {readers} reader(s), {args.seconds:g} s ...")
            rows.append(measure(tr, readers, args.seconds, args.rate))
    kills: dict[str, dict[str, Any]] = {}
    if not args.no_kill:
        for victims in ("writer", "reader", "both"):
            for tr in transports:
                console.print(f"{tr}: kill -9 {victims} ...")
                kills.setdefault(tr, {})[victims] = kill_scenario(tr, victims)
    ratios = print_report(rows, kills)
    if args.json:
        out = {
            "payload_floats": PAYLOAD,
            "rate_hz": args.rate,
            "seconds": args.seconds,
            "ring_slots": RING_SLOTS,
            "iceoryx2_buffer": IOX_BUFFER,
            "idle_sleep_s": IDLE_SLEEP,
            "iceoryx2_skipped": missing,
            "iceoryx2_present_before": present,
            "runs": rows,
            "ratios_iceoryx2_over_ring": ratios,
            "kill": kills,
        }
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        console.print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
