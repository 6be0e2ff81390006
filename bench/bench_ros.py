"""ROS 2 end-to-end latency and loop jitter of a cartesio server (three to six processes).

    .venv/bin/python bench/bench_ros.py [--samples 150] [--flood-rate 5000] [--json out.json]

For each scenario a fresh server (``python -m cartesio_cli.ros.server``, Panda, 1 kHz loop,
``solution`` every tick) runs: its control loop in a control process of its own, the ROS 2
bridge in another (``--threaded`` runs the old single-process server for comparison). This
process probes it:

* **latency** — with the arm at rest, publish a 1 mm step on ``/cartesian/Hand/reference``
  and find the first ``/cartesian/solution`` whose joint velocities moved. *End to end* is that
  solution's header stamp (taken by the bridge when it publishes) minus the probe's publish
  time (one host, one clock); *round trip* adds the way back (the probe's receive time).
  The arm is brought back to rest before the next step (alternating up and down).
* **jitter** — the control loop's own timing over the scenario (period deviation RMS and p99,
  compute time p50/p99, overruns), printed by the control process when it stops.

Scenarios: ``quiet`` (the probe only), ``flood`` (one more process publishing, at
``--flood-rate``, the unchanged reference of a second Cartesian task — ``Elbow``, like a
teleoperation stream — or with ``--flood posture`` the Postural posture; the arm stays at
rest either way), ``record`` (the flood, with the control process recording the run to a
bag) and ``web`` (the recording flood, plus the 3-D page served by a process of its own
attached to the control process, as ``cartesio run --web`` serves it, and open in a headless
Chromium for the whole scenario: :mod:`web_peer`; skipped without Chromium); and, as the
machine's baseline, the control process alone for 10 s (no client at all), measured before
every scenario: the jitter ratios are to the median of those windows.
The other machine baseline, ``dds_floor`` (:mod:`dds_floor`), is the floor of one ROS 2 hop
on this host: two fresh rclpy processes on events executors (as the bridge's reference
topics) ping-pong a PoseStamped at 200 Hz, one way being half the round trip (run even when
``--scenarios`` leaves the ROS scenarios out). It is there because the issue's target,
reference -> solution p99 <= 2 ms, includes one such hop plus the wait for the next 1 ms tick,
so the floor tells whether the target is reachable on this machine at all.
Every process: discovery on this host only, a private domain id, logs in a temp folder.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STACK = {
    "robot": str(ROOT / "robots" / "panda.yaml"),
    "stack": [["Hand"], ["Elbow", "Postural"]],
    "constraints": ["JointLimits", "VelocityLimits"],
    "Hand": {"type": "Cartesian", "distal_link": "panda_hand_tcp", "lambda": 0.2},
    "Elbow": {"type": "Cartesian", "distal_link": "panda_link4", "indices": [0, 1, 2]},
    "Postural": {"type": "Postural", "lambda": 0.1},
    "JointLimits": {"type": "JointLimits"},
    "VelocityLimits": {"type": "VelocityLimits"},
}
STEP = 1e-3  # m
MOVING = 2e-5  # rad/s: the first tick of a 1 mm jerk-limited step moves ~1e-4 rad/s
AT_REST = 2e-6  # rad/s
STOP = threading.Event()  # the flood process ends on SIGINT, after printing its count
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"  # Debian's, as tests/test_web.py
# As tests/test_web.py starts it: no network chatter, a fresh profile, WebGL on the CPU.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--window-size=900,650",
]


# ---------------------------------------------------------------------- flood process
def flood(rate: float, duration: float, kind: str) -> None:
    """Publish an unchanged reference at ``rate`` Hz for ``duration`` s (until SIGINT).

    ``pose``: the Elbow task's reference pose (PoseStamped, as a teleoperation stream);
    ``posture``: the Postural reference posture (JointState). Either keeps the arm at rest.
    """
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from cartesio_cli.ros.conversions import doubles, pose_msg, stamp_now
    from cartesio_cli.ros.node import RosNode
    from cartesio_cli.ros.transport import RosTransport

    with RosNode(f"bench_flood_{os.getpid()}", events=True, start_parameter_services=False) as ros:
        transport = RosTransport(ros)
        ros.start()
        transport.wait_for_server(30.0)
        tasks = transport.snapshot().tasks
        msg: Any
        if kind == "posture":
            posture = tasks["Postural"].posture_reference or {}
            publisher = ros.node.create_publisher(JointState, "/cartesian/Postural/reference", 10)
            msg = JointState(name=list(posture))
            msg.position = doubles(list(posture.values()))
        else:
            publisher = ros.node.create_publisher(PoseStamped, "/cartesian/Elbow/reference", 10)
            msg = PoseStamped(pose=pose_msg(tasks["Elbow"].reference))
        period, sent = 1.0 / rate, 0
        start = time.perf_counter()
        while (now := time.perf_counter()) - start < duration and not STOP.is_set():
            msg.header.stamp = stamp_now()
            publisher.publish(msg)
            sent += 1
            delay = start + sent * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        print(json.dumps({"sent": sent, "rate": sent / (now - start)}), flush=True)


# ---------------------------------------------------------------------- baseline process
def bare(duration: float, folder: Path, rt: list[str]) -> dict[str, Any]:
    """The control process alone (no client, no ROS; real-time options ``rt``): the
    machine's own jitter."""
    stack = folder / "bench_ros.yaml"
    stack.write_text(yaml.safe_dump(STACK))
    command = [sys.executable, "-m", "cartesio_cli.control_process", str(stack), *rt]
    command += ["--name", f"bench-bare-{os.getpid()}", "--duration", f"{duration:g}"]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stdout.splitlines() if line.startswith("timing: ")]
    if not lines:
        raise RuntimeError(f"the control process failed: {done.stderr[-2000:]}")
    return _loop_figures(json.loads(lines[-1][len("timing: ") :]))


def _loop_figures(t: dict[str, Any]) -> dict[str, Any]:
    return {
        "period_mean_ms": round(t["period_mean"] * 1e3, 4),
        "jitter_rms_ms": round(t["jitter_rms"] * 1e3, 4),
        "jitter_p99_ms": round(t["jitter_p99"] * 1e3, 4),
        "compute_p50_ms": round(t["compute_p50"] * 1e3, 4),
        "compute_p99_ms": round(t["compute_p99"] * 1e3, 4),
        "overruns": int(t["overruns"]),
        "ticks": int(t["ticks"]),
        "overruns_percent": round(100.0 * t["overruns"] / max(1, t["ticks"]), 3),
    }


# ---------------------------------------------------------------------- probe
class Probe:
    """Steps the Hand reference and times the solution's reaction."""

    def __init__(self) -> None:
        from cartesio_msgs.msg import Heartbeat
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        from cartesio_cli.ros.node import RosNode
        from cartesio_cli.ros.transport import RosTransport

        self.ros = RosNode(
            f"bench_probe_{os.getpid()}", events=True, start_parameter_services=False
        )
        self.transport = RosTransport(self.ros)
        node = self.ros.node
        self.reference = node.create_publisher(PoseStamped, "/cartesian/Hand/reference", 10)
        self._cond = threading.Condition()
        # (sequence number, (stamp, received, max |v|)) of the recent solutions
        self._solutions: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=5000)
        self._count = 0
        self.heartbeat: Any = None
        node.create_subscription(JointState, "/cartesian/solution", self._on_solution, 1000)
        node.create_subscription(Heartbeat, "/cartesian/heartbeat", self._on_heartbeat, 10)
        self.ros.start()
        self.transport.wait_for_server(60.0)

    def _on_solution(self, msg: Any) -> None:
        received = time.time()
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        speed = float(np.max(np.abs(np.asarray(msg.velocity)))) if len(msg.velocity) else 0.0
        with self._cond:
            self._count += 1
            self._solutions.append((self._count, (stamp, received, speed)))
            self._cond.notify_all()

    def _on_heartbeat(self, msg: Any) -> None:
        self.heartbeat = msg

    def _wait(
        self, condition: Any, timeout: float, after: int
    ) -> tuple[int, tuple[float, float, float]] | None:
        """The first solution numbered above ``after`` that meets ``condition``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for seq, item in self._newer_than(after):
                    if condition(item):
                        return seq, item
                    after = seq
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def _newer_than(self, after: int) -> list[tuple[int, tuple[float, float, float]]]:
        """The kept solutions numbered above ``after``, oldest first (from the newest end:
        scanning all 5000 at every wake-up made the probe the busiest process here)."""
        newer = []
        for seq, item in reversed(self._solutions):
            if seq <= after:
                break
            newer.append((seq, item))
        return newer[::-1]

    def wait_rest(self, timeout: float = 5.0) -> bool:
        """Until 20 consecutive solutions are at rest."""
        deadline = time.monotonic() + timeout
        with self._cond:
            seq = self._count
        calm = 0
        while time.monotonic() < deadline:
            found = self._wait(lambda _s: True, 1.0, seq)
            if found is None:
                return False
            seq, item = found
            calm = calm + 1 if item[2] < AT_REST else 0
            if calm >= 20:
                return True
        return False

    def step(self, pose: Any, dz: float) -> tuple[float, float] | None:
        """Publish ``pose`` moved by ``dz``; (end-to-end, round-trip) seconds, or None."""
        from geometry_msgs.msg import PoseStamped

        from cartesio_cli.ros.conversions import pose_msg, stamp_now

        target = pose.copy()
        target.translation = pose.translation + np.array([0.0, 0.0, dz])
        msg = PoseStamped(pose=pose_msg(target))
        with self._cond:
            after = self._count
        msg.header.stamp = stamp_now()
        sent = time.time()
        self.reference.publish(msg)
        found = self._wait(lambda s: s[2] > MOVING and s[0] >= sent, 2.0, after)
        if found is None:
            return None
        stamp, received, _speed = found[1]
        return stamp - sent, received - sent

    def run(self, samples: int) -> dict[str, Any]:
        """``samples`` steps; latency percentiles in ms."""
        if not self.wait_rest(10.0):
            raise RuntimeError("the arm never came to rest")
        pose = self.transport.snapshot().tasks["Hand"].reference
        assert pose is not None
        end_to_end, round_trip, missed = [], [], 0
        offset = 0.0
        for i in range(samples):
            offset = STEP if i % 2 == 0 else 0.0
            measured = self.step(pose, offset)
            if measured is None:
                missed += 1
            else:
                end_to_end.append(measured[0])
                round_trip.append(measured[1])
            self.wait_rest(5.0)
        return {
            "samples": len(end_to_end),
            "missed": missed,
            "end_to_end_ms": _percentiles(end_to_end),
            "round_trip_ms": _percentiles(round_trip),
        }

    def close(self) -> None:
        """Leave the graph."""
        self.ros.close()


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    ms = np.asarray(values) * 1e3
    return {
        "p50": round(float(np.percentile(ms, 50)), 3),
        "p99": round(float(np.percentile(ms, 99)), 3),
        "max": round(float(ms.max()), 3),
    }


# ---------------------------------------------------------------------- scenarios
def _start_server(
    stack: Path, env: dict[str, str], duration: float, options: list[str]
) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "cartesio_cli.ros.server", str(stack), "--rate", "1000"]
    command += ["--duration", f"{duration:g}", *options]
    return subprocess.Popen(
        command, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _stop(process: subprocess.Popen[str], sig: int = signal.SIGINT) -> str:
    """Stop ``process`` (``sig``, SIGKILL after 20 s); the rest of its output."""
    if process.poll() is None:
        process.send_signal(sig)
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)
    return process.stdout.read() if process.stdout else ""


def _expect(process: subprocess.Popen[str], prefix: str) -> str:
    """The rest of ``process``'s next output line starting with ``prefix``.

    Waits no longer than the process lives (the web process ends itself when it cannot say).
    """
    assert process.stdout is not None
    seen = []
    for line in process.stdout:
        if line.startswith(prefix):
            return line[len(prefix) :].strip()
        seen.append(line)
    raise RuntimeError(f"no {prefix!r} from {process.args}: {''.join(seen)[-2000:]}")


def _start_web(
    core: str, env: dict[str, str], folder: Path
) -> tuple[subprocess.Popen[str], subprocess.Popen[str]]:
    """The web process serving control process ``core``'s page on a free port, and a
    headless Chromium on it, once the page's script runs in it (:mod:`web_peer`)."""
    with (folder / "web.log").open("w") as log:
        web = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("web_peer.py")), core],
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
        )
    try:
        url = _expect(web, "url: ")
        with (folder / "chromium.log").open("w") as log:
            browser = subprocess.Popen(
                [CHROMIUM, *CHROMIUM_ARGS, f"--user-data-dir={folder / 'chromium'}", url],
                stdout=log,
                stderr=subprocess.STDOUT,
                text=True,
            )
    except BaseException:
        _stop(web)
        raise
    try:
        _expect(web, "connected: ")
    except BaseException:
        _stop(web)
        _stop(browser, signal.SIGTERM)
        raise
    return web, browser


def _ros_env(name: str, folder: Path) -> dict[str, str]:
    """The environment of ``name``'s ROS processes (this one's too, from now on): discovery
    on this host only, a private domain id, logs in ``folder``."""
    domain = 1 + (os.getpid() + 7 * len(name)) % 100
    env = dict(os.environ)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=str(domain),
        ROS_LOG_DIR=str(folder / "log"),
    )
    os.environ.update({k: v for k, v in env.items() if k.startswith("ROS_")})
    return env


def scenario(
    name: str,
    samples: int,
    flood_rate: float,
    folder: Path,
    kind: str = "pose",
    options: list[str] | None = None,
    web: bool = False,
) -> dict[str, Any]:
    """One fresh server (with ``options``), the probe, and optionally the flood and (``web``)
    the web page, open in a headless Chromium."""
    env = _ros_env(name, folder)
    stack = folder / "bench_ros.yaml"
    stack.write_text(yaml.safe_dump(STACK))
    budget = 30.0 + samples * 0.5
    options = list(options or [])
    core = f"bench-web-{os.getpid()}"
    if web:
        from web_peer import CONNECT_TIMEOUT  # bench/ is on sys.path when run as a script

        budget += CONNECT_TIMEOUT
        options += ["--name", core]  # the web process attaches to it by this name
    server = _start_server(stack, env, budget + 60.0, options)
    flooder: subprocess.Popen[str] | None = None
    probe: Probe | None = None
    pages: tuple[subprocess.Popen[str], subprocess.Popen[str]] | None = None
    page_report: dict[str, Any] | None = None
    try:
        probe = Probe()  # once the server is ready
        if web:
            pages = _start_web(core, env, folder)
        if flood_rate > 0:
            flooder = subprocess.Popen(
                [sys.executable, __file__, "--flood-only", str(flood_rate), str(budget), kind],
                env=env,
                cwd=ROOT,
                stdout=subprocess.PIPE,
                text=True,
            )
            time.sleep(3.0)  # discovery and ramp-up of the flood
        start = time.monotonic()
        result = probe.run(samples)
        result["seconds"] = round(time.monotonic() - start, 1)
        time.sleep(0.5)
        heartbeat = probe.heartbeat
        if heartbeat is not None:
            result["loop"] = {
                "rate_hz": heartbeat.rate,
                "period_mean_ms": round(heartbeat.period_mean * 1e3, 4),
                "jitter_rms_ms": round(heartbeat.jitter_rms * 1e3, 4),
                "jitter_p99_ms": round(heartbeat.jitter_p99 * 1e3, 4),
                "compute_p50_ms": round(heartbeat.compute_p50 * 1e3, 4),
                "compute_p99_ms": round(heartbeat.compute_p99 * 1e3, 4),
                "overruns": int(heartbeat.overruns),
                "ticks": int(heartbeat.tick),
                "dropped_snapshots": int(heartbeat.dropped_snapshots),
                "rejected": int(heartbeat.rejected_commands),
            }
    finally:
        if flooder is not None:
            flooder.send_signal(signal.SIGINT)
            try:
                out, _ = flooder.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                flooder.kill()
                out, _ = flooder.communicate()
            lines = [line for line in out.splitlines() if line.startswith("{")]
            if lines:
                result_flood = json.loads(lines[-1])
                if "result" in locals():
                    result["flood"] = result_flood
        if pages is not None:
            lines = [line for line in _stop(pages[0]).splitlines() if line.startswith("{")]
            _stop(pages[1], signal.SIGTERM)  # after the web process's count, not during it
            if lines:
                page_report = json.loads(lines[-1])
        if probe is not None:
            probe.close()
        output = _stop(server)
    if page_report is not None:
        # open for the whole scenario: at least one browser at every sample
        result["web"] = {**page_report, "page_open": page_report["clients_min"] >= 1}
    timing = [line for line in output.splitlines() if line.startswith("timing: ")]
    if timing:
        result["loop_total"] = _loop_figures(json.loads(timing[-1][len("timing: ") :]))
    return result


def main() -> None:
    """Run the scenarios and print (and optionally save) the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=150)
    parser.add_argument("--flood-rate", type=float, default=5000.0)
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument(
        "--flood", choices=("pose", "posture"), default="pose", help="what the flood publishes"
    )
    parser.add_argument("--flood-only", nargs=3, help=argparse.SUPPRESS)
    parser.add_argument(
        "--threaded", action="store_true", help="also run the single-process server (reference)"
    )
    parser.add_argument(
        "--rt-priority", type=int, help="SCHED_FIFO priority of the control process (1-99)"
    )
    parser.add_argument("--rt-cpu", type=int, help="pin the control process to this CPU")
    parser.add_argument(
        "--scenarios", nargs="+", help="only these (quiet, flood, record, web, threaded_...)"
    )
    args = parser.parse_args()
    if args.flood_only:
        signal.signal(signal.SIGINT, lambda *_: STOP.set())
        flood(float(args.flood_only[0]), float(args.flood_only[1]), args.flood_only[2])
        return
    from cartesio_cli.ros.env import ros_available

    missing = ros_available()
    if missing:
        sys.exit(f"ROS 2 is not available: {missing}")
    rt = [] if args.rt_priority is None else ["--rt-priority", str(args.rt_priority)]
    rt += [] if args.rt_cpu is None else ["--rt-cpu", str(args.rt_cpu)]
    results: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "load": os.getloadavg()},
        "flood_kind": args.flood,
        "control_process": rt,
    }
    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        folder = Path(tmp)
        print("baseline (the control process alone)...", file=sys.stderr, flush=True)
        results["baseline"] = bare(10.0, folder, rt)
        print("dds floor (one ROS 2 hop, ping-pong)...", file=sys.stderr, flush=True)
        from dds_floor import floor  # bench/ is on sys.path when run as a script

        results["dds_floor"] = floor(max(500, 5 * args.samples), _ros_env("dds_floor", folder))
        scenarios = [
            ("quiet", 0.0, rt),
            ("flood", args.flood_rate, rt),
            ("record", args.flood_rate, [*rt, "--record", str(folder / "bag")]),
            ("web", args.flood_rate, [*rt, "--record", str(folder / "bag_web")]),
        ]
        if args.threaded:
            scenarios += [
                ("threaded_quiet", 0.0, ["--threaded"]),
                ("threaded_flood", args.flood_rate, ["--threaded"]),
            ]
        if args.scenarios:
            scenarios = [s for s in scenarios if s[0] in args.scenarios]
        if not Path(CHROMIUM).exists() and any(s[0] == "web" for s in scenarios):
            print(f"skipping web: no Chromium at {CHROMIUM}", file=sys.stderr, flush=True)
            scenarios = [s for s in scenarios if s[0] != "web"]
        baselines = [results["baseline"]]
        for name, rate, options in scenarios:
            if name != scenarios[0][0]:  # the first follows the opening baseline
                print(f"baseline before {name}...", file=sys.stderr, flush=True)
                baselines.append(bare(10.0, folder, rt))
            print(f"scenario {name}...", file=sys.stderr, flush=True)
            results[name] = scenario(
                name, args.samples, rate, folder, args.flood, options, web=name == "web"
            )
        # This VM's own jitter moves by 2-3x between 10 s windows: the ratios are to the
        # median of the loop alone measured before every scenario, all listed.
        results["baselines_jitter_rms_ms"] = [b["jitter_rms_ms"] for b in baselines]
        base = float(np.median(results["baselines_jitter_rms_ms"]))
        results["baseline_jitter_rms_ms"] = round(base, 4)
        # During the probe's steps (the bridge's heartbeat: its last 10,000 ticks), and over
        # the control process's whole life (bridge start-up and discovery included).
        results["jitter_ratio_to_baseline"] = {
            name: {
                "scenario": round(results[name]["loop"]["jitter_rms_ms"] / base, 2),
                "whole_run": round(results[name]["loop_total"]["jitter_rms_ms"] / base, 2),
            }
            for name, _, _ in scenarios
            if "loop" in results[name] and "loop_total" in results[name]
        }
    print(json.dumps(results, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
