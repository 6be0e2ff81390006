"""Where the web page listens: this machine only, unless the user asks for more.

Read from the kernel's socket table (/proc/net/tcp*), so no traffic leaves the loopback.
Also the page without a browser: markers follow references, waypoint mode, sliders.
"""

from __future__ import annotations

import ipaddress
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT

from cartesio_cli.client.connection import local_link
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.viz import WebHandle, is_loopback, start_web

pytest.importorskip("viser")
pytest.importorskip("yourdfpy")

LISTEN = "0A"


def listening_addresses(port: int) -> set[str]:
    """Local addresses of the TCP sockets listening on ``port`` (IPv4 and IPv6)."""
    found: set[str] = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        path = Path(table)
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            address, hexport = fields[1].split(":")
            if fields[3] != LISTEN or int(hexport, 16) != port:
                continue
            raw = bytes.fromhex(address)
            # The kernel prints each 32-bit word in host (little-endian) order.
            words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            found.add(str(ipaddress.ip_address(words)))
    return found


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.fixture(scope="module")
def web() -> Iterator[WebHandle]:
    with local_link(ROOT / "stacks" / "panda.yaml") as link:
        handle = start_web(link, port=0)
        yield handle
        handle.close()


def test_the_page_listens_on_loopback_only_by_default(web: WebHandle) -> None:
    addresses = listening_addresses(web.port)
    assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses
    assert web.url == f"http://127.0.0.1:{web.port}"
    # No public share tunnel, even if a page asks for one.
    assert web.server.request_share_url() is None


def test_listening_beyond_localhost_needs_an_explicit_host(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with local_link(ROOT / "stacks" / "panda.yaml") as link:
        handle = start_web(link, host="0.0.0.0", port=0)
        try:
            assert listening_addresses(handle.port) == {"0.0.0.0"}
            assert "anyone who can reach this machine" in capsys.readouterr().err
        finally:
            handle.close()
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2")


def test_markers_follow_references_sent_by_another_client(web: WebHandle) -> None:
    assert web.page is not None and isinstance(web.client, CartesianClient)
    assert isinstance(web.client.transport, LocalTransport) and web.client.transport.source == "web"
    other = web.client.transport.runner
    hand = CartesianClient(LocalTransport(other, source="repl")).get_task("EndEffector")
    start = hand.get_pose_reference()[0]
    goal = pin.SE3(start.rotation, start.translation + [0.0, 0.05, 0.0])
    hand.set_pose_reference(goal)
    marker = web.page.markers["EndEffector"]
    assert wait_for(lambda: np.allclose(marker.handle.position, goal.translation, atol=1e-4))


def test_waypoint_mode_records_then_sends_a_trajectory(web: WebHandle) -> None:
    assert web.page is not None
    marker = web.page.markers["EndEffector"]
    hand = web.client.get_task("EndEffector")
    assert hand.wait_reach(5.0)
    start = hand.get_pose_reference()[0]
    marker.set_mode("waypoints")
    for offset in ([0.0, 0.0, -0.04], [0.03, 0.0, -0.04]):
        marker.handle.position = tuple(start.translation + offset)
        marker.add_waypoint(0.3)
    assert [t for t, _ in marker.waypoints] == pytest.approx([0.3, 0.6])
    assert np.allclose(hand.get_pose_reference()[0].translation, start.translation)  # not sent
    assert marker.send_waypoints() == 2
    assert web.page.sender.flush()
    assert hand.get_task_state() == "reaching"
    assert hand.wait_reach(5.0)
    final = hand.get_pose_reference()[0].translation
    assert np.allclose(final, start.translation + [0.03, 0.0, -0.04], atol=1e-6)
    marker.set_mode("continuous")


def test_panel_follows_the_controller_and_reports_errors(web: WebHandle) -> None:
    assert web.page is not None
    hand = web.client.get_task("EndEffector")
    hand.set_control_mode("velocity")
    panel = web.page.panels["EndEffector"]
    try:
        assert wait_for(lambda: panel.mode.value == "velocity", 5)
        web.page.markers["EndEffector"].send_marker_pose()  # a drag in velocity mode
        assert web.page.sender.flush()
        assert "need position mode" in web.page.status.message
    finally:
        hand.set_control_mode("position")
    assert "Postural" in web.page.postural
    sliders = web.page.postural["Postural"].sliders
    assert set(sliders) == {f"panda_joint{i}" for i in range(1, 8)}
