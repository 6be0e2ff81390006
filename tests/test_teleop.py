"""Keyboard teleoperation: a scripted terminal jog, and the key map, jogger and gamepad."""

from __future__ import annotations

import io
import os
import re
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from conftest import ROOT

from cartesio_cli.client.connection import Link, local_link
from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.handles import DEFAULT_VELOCITY_TTL
from cartesio_cli.teleop import gamepad
from cartesio_cli.teleop.app import Teleop
from cartesio_cli.teleop.gamepad import PadState, pad_direction, pressed
from cartesio_cli.teleop.jogger import Jogger
from cartesio_cli.teleop.keyboard import decode
from cartesio_cli.teleop.keymap import SPEEDS, action_for, speed_step, twist

pexpect = pytest.importorskip("pexpect")

STATUS = re.compile(
    r"t (?P<t>\d+\.\d+) \| x (?P<x>[-+]\d+\.\d+) y (?P<y>[-+]\d+\.\d+) z (?P<z>[-+]\d+\.\d+) \| "
    r"v (?P<v>\d+\.\d+) w (?P<w>\d+\.\d+) \| cmd (?P<cmd>[-\d.]+) \| (?P<state>\w+)"
)
BRAKE_TIME = 0.1  # s: from 0.05 m/s to rest within the default jerk/acceleration limits
STATUS_PERIOD = 0.1


def _statuses(text: str) -> list[dict[str, float | str]]:
    rows: list[dict[str, float | str]] = []
    for m in STATUS.finditer(text):
        row: dict[str, float | str] = {k: float(v) for k, v in m.groupdict().items() if k != "state"
                                      and v != "-"}  # fmt: skip
        row["state"] = m["state"]
        rows.append(row)
    return rows


def test_keyboard_jog_moves_the_task_and_it_stops_within_the_velocity_ttl() -> None:
    child = pexpect.spawn(
        sys.executable,
        ["-m", "cartesio_cli.teleop", "stacks/panda.yaml", "--task", "EndEffector",
         "--no-gamepad"],
        cwd=str(ROOT), env={**os.environ, "TERM": "xterm"}, encoding="utf-8", timeout=60,
        dimensions=(30, 220),
    )  # fmt: skip
    child.delaybeforesend = None
    child.expect(r"cmd - \| holding")
    # Hold 'w' (+x in the base link) as a keyboard's auto-repeat would: ~30 key events/s.
    for _ in range(25):
        child.send("w")
        time.sleep(0.033)
    time.sleep(1.0)  # keys stop
    child.send("q")
    child.expect(pexpect.EOF)
    rows = _statuses(child.before)
    child.close()
    assert child.exitstatus == 0, child.before[-500:]
    moving = [r for r in rows if r["state"] == "moving"]
    # At the commanded speed while the commands live; braking (v below it) after their TTL.
    streaming = [r for r in moving if float(r["t"]) - float(r["cmd"]) <= DEFAULT_VELOCITY_TTL]
    assert streaming and all(r["v"] == pytest.approx(0.05, abs=1e-3) for r in streaming)
    assert all(float(r["v"]) <= 0.05 + 1e-3 for r in moving)
    last_cmd = max(float(r["cmd"]) for r in rows if "cmd" in r)
    first, final = rows[0], rows[-1]
    # It moved along +x only, about 0.05 m/s for as long as the keys came.
    assert float(final["x"]) - float(first["x"]) > 0.02
    assert float(final["y"]) == float(first["y"]) and float(final["z"]) == float(first["z"])
    # ...and it stopped: the first line at rest is within TTL + braking (+ one refresh) of the
    # last command, in control time; it then holds still.
    rest = next(r for r in rows if "cmd" in r and float(r["cmd"]) == last_cmd and r["v"] == 0.0)
    assert float(rest["t"]) - last_cmd <= DEFAULT_VELOCITY_TTL + BRAKE_TIME + STATUS_PERIOD + 0.05
    after = [r for r in rows if float(r["t"]) >= float(rest["t"])]
    assert len(after) >= 3 and {r["x"] for r in after} == {rest["x"]}
    assert all(r["state"] == "holding" for r in after)
    # The distance covered after the last command fits the time-to-live and the braking.
    before_last = [r for r in rows if float(r["t"]) <= last_cmd]
    travelled = float(rest["x"]) - float(before_last[-1]["x"])
    assert travelled <= 0.05 * (last_cmd - float(before_last[-1]["t"]) + DEFAULT_VELOCITY_TTL
                                + BRAKE_TIME)  # fmt: skip


# --------------------------------------------------------------------------- in process
@pytest.fixture(scope="module")
def link() -> Iterator[Link]:
    with local_link(ROOT / "stacks" / "panda.yaml") as running:
        yield running


def test_jogger_switches_to_velocity_mode_and_back(link: Link) -> None:
    client = link.client("teleop")
    jogger = Jogger(client, speed=0.05)
    assert jogger.tasks == ["EndEffector"]  # the postural task cannot be jogged
    jogger.select(0)
    proxy = client.get_task("EndEffector")
    assert proxy.get_control_mode() == "velocity"
    start = proxy.get_current_pose().translation.copy()
    for _ in range(10):
        jogger.command(action_for("r").direction)  # +z
        time.sleep(0.03)
    assert proxy.wait_reach(2.0)
    assert proxy.get_current_pose().translation[2] - start[2] > 0.01
    jogger.faster()
    assert jogger.linear_speed == SPEEDS[speed_step(0.05) + 1]
    jogger.close()
    assert proxy.get_control_mode() == "position"
    with pytest.raises(CartesioError, match="cannot jog 'Postural'"):
        jogger.select_name("Postural")


def test_jogger_reports_a_disabled_task_instead_of_enabling_it(link: Link) -> None:
    client = link.client("teleop")
    proxy = client.get_task("EndEffector")
    proxy.set_active(False)
    try:
        jogger = Jogger(client)
        jogger.select(0)
        assert "disabled" in jogger.message
        jogger.command(action_for("w").direction)
        assert "velocity mode" in jogger.message and not proxy.get_active()
    finally:
        proxy.set_active(True)


def test_key_map_and_escape_sequences() -> None:
    assert decode("w\x1b[A\x1b[6~\x1bq") == ["w", "UP", "PGDN", "ESC", "q"]
    assert decode("\x1b[1;5Cx") == ["x"]  # unknown sequences are skipped whole
    up = action_for("UP")
    assert up.kind == "move" and up.direction is not None and up.direction[0] == 1.0
    assert action_for("j").direction is not None and action_for("j").direction[5] == 1.0
    assert action_for("3").kind == "select" and action_for("3").index == 2
    assert action_for("q").kind == "quit" and action_for("z").kind == "none"
    assert np.allclose(twist(np.eye(6)[3], 0.1), [0, 0, 0, 0.5, 0, 0])


def test_gamepad_mapping_and_missing_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    rest = PadState([0.0, 0.0, -1.0, 0.0, 0.0, -1.0], [False] * 6)
    assert not np.any(pad_direction(rest))
    pushed = PadState([0.05, -1.0, -1.0, 0.5, 0.0, 1.0], [False, True, False, False, False, True])
    assert np.allclose(pad_direction(pushed), [1.0, 0.0, 1.0, 0.0, 0.0, -0.5])
    assert pressed(rest, pushed) == ["next", "faster"] and pressed(pushed, pushed) == []
    monkeypatch.setitem(sys.modules, "pygame", None)
    pad, why = gamepad.open_gamepad()
    assert pad is None and "pip install pygame" in why


class FakeStick:
    """A joystick as pygame shows one: axes and buttons set by the test."""

    def __init__(self) -> None:
        self.axes = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0]
        self.buttons = [False] * 6

    def get_name(self) -> str:
        return "fake pad"

    def get_numaxes(self) -> int:
        return len(self.axes)

    def get_axis(self, i: int) -> float:
        return self.axes[i]

    def get_numbuttons(self) -> int:
        return len(self.buttons)

    def get_button(self, i: int) -> bool:
        return self.buttons[i]


class FakePygame:
    class event:  # noqa: N801 - pygame's module name
        @staticmethod
        def pump() -> None:
            pass

    @staticmethod
    def quit() -> None:
        pass


def test_a_gamepad_stick_jogs_while_deflected_and_stops_when_released(link: Link) -> None:
    client = link.client("teleop")
    stick = FakeStick()
    pad = gamepad.Gamepad(FakePygame, stick)
    jogger = Jogger(client, speed=0.05)
    jogger.select(0)
    teleop = Teleop(jogger, io.StringIO(), pad=pad)
    proxy = client.get_task("EndEffector")
    start = proxy.get_current_pose().translation.copy()
    stick.axes[1] = -1.0  # left stick forward: +x
    for _ in range(15):
        teleop.handle_pad()
        time.sleep(0.02)
    assert proxy.get_task_state() == "reaching"
    stick.axes[1] = 0.0  # released: nothing more is sent, the TTL stops the task
    teleop.handle_pad()
    assert proxy.wait_reach(DEFAULT_VELOCITY_TTL + 1.0)
    moved = proxy.get_current_pose().translation - start
    assert moved[0] > 0.005 and abs(moved[1]) < 1e-6
    stick.buttons[5] = True  # RB: faster
    teleop.handle_pad()
    assert jogger.linear_speed == SPEEDS[speed_step(0.05) + 1]
    jogger.close()
    pad.close()
