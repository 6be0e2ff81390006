"""The force reference of ``Interaction`` and ``Force`` tasks through the faces: the
in-process handle, commands, a threaded loop's client, the control process's rows (the
ROS 2 topic: tests/test_force_reference_ros.py; pressing a table: tests/test_interaction.py)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from conftest import ROOT, panda_impedance_stack

from cartesio_cli.errors import CartesioError
from cartesio_cli.runtime.client import CartesianClient, LocalTransport
from cartesio_cli.runtime.commands import Command
from cartesio_cli.runtime.runner import RealtimeRunner
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict

STIFFNESS = 400.0  # N/m
G1_TORQUE = ROOT / "stacks" / "g1_torque.yaml"


def _impedance_session() -> Session:
    return Session.build(problem_from_dict(panda_impedance_stack(STIFFNESS), ROOT / "t.yaml"))


def test_a_force_reference_in_free_space_moves_the_hand_by_f_over_k() -> None:
    """Nothing to push against: the spring balances the commanded force, the hand settles
    ``F / K`` along it, and back on its reference when the force is taken away."""
    session = Session.build(
        problem_from_dict(panda_impedance_stack(STIFFNESS), ROOT / "stacks" / "t.yaml")
    )
    loop = session.loop
    hand = loop.controller.get_task("Hand")
    start = hand.get_current_pose().translation.copy()
    hand.set_force_reference([8.0, 0.0, -4.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(hand.get_force_reference(), [8.0, 0, -4.0, 0, 0, 0])
    for _ in range(3000):
        loop.tick()
    moved = hand.get_current_pose().translation - start
    np.testing.assert_allclose(moved, [8.0 / STIFFNESS, 0.0, -4.0 / STIFFNESS], atol=1e-3)
    hand.set_force_reference([0.0] * 6)
    for _ in range(3000):
        loop.tick()
    assert np.linalg.norm(hand.get_current_pose().translation - start) < 1e-3
    assert loop.stats.statuses == {"ok": 6000}


@pytest.mark.parametrize(
    ("wrench", "match"),
    [
        ([0.0, 0.0, float("nan"), 0, 0, 0], r"wrench\[2\] must be a finite number"),
        ([0.0] * 5, "wrench"),
        ([0.0, 2e4, 0, 0, 0, 0], r"wrench\[1\] must be a finite number in \[-10000, 10000\]"),
        ("ten newtons", "wrench"),
    ],
)
def test_a_malformed_force_reference_is_refused_naming_it(wrench: Any, match: str) -> None:
    session = Session.build(
        problem_from_dict(panda_impedance_stack(STIFFNESS), ROOT / "stacks" / "t.yaml")
    )
    hand = session.loop.controller.get_task("Hand")
    with pytest.raises(CartesioError, match=match):
        hand.set_force_reference(wrench)
    np.testing.assert_array_equal(hand.get_force_reference(), np.zeros(6))
    command = Command("set_force_reference", "Hand", {"wrench": wrench})
    with pytest.raises(CartesioError):
        command.validate()


def test_a_task_without_a_force_reference_says_so() -> None:
    session = Session.build(
        problem_from_dict(panda_impedance_stack(STIFFNESS), ROOT / "stacks" / "t.yaml")
    )
    loop = session.loop
    future = loop.commands.submit(Command("set_force_reference", "Postural", {"wrench": [0] * 6}))
    loop.tick()
    with pytest.raises(CartesioError, match="a Postural task has no 'set_force_reference'"):
        future.result(timeout=1.0)
    assert loop.stats.statuses == {"ok": 1}


def test_a_threaded_loops_client_sets_and_reads_the_force_reference() -> None:
    session = Session.build(
        problem_from_dict(panda_impedance_stack(STIFFNESS), ROOT / "stacks" / "t.yaml")
    )
    runner = RealtimeRunner(session.loop)
    runner.start()
    try:
        hand = CartesianClient(LocalTransport(runner)).get_task("Hand")
        hand.set_force_reference([0.0, 0.0, -10.0, 0.0, 0.5, 0.0])  # applied when it returns
        deadline = time.monotonic() + 2.0  # queries read the last published snapshot
        while time.monotonic() < deadline and hand.get_force_reference()[2] != -10.0:
            time.sleep(0.005)
        np.testing.assert_array_equal(hand.get_force_reference(), [0, 0, -10.0, 0, 0.5, 0])
        with pytest.raises(CartesioError, match="no force reference"):
            CartesianClient(LocalTransport(runner)).get_task("Postural").get_force_reference()
    finally:
        runner.stop()
        session.close()


def test_a_force_tasks_reference_shifts_the_weight_between_the_feet() -> None:
    """G1 standing on torques: the soles' ``Force`` tasks (lowest level) pull the wrenches
    towards their references wherever the levels above leave freedom: weighed against the
    posture (1e-3), asking the left sole for 60 % of the weight moves the split from 50/50
    there, the total unchanged."""
    session = Session.build(G1_TORQUE)
    loop = session.loop
    ci = loop.controller
    for _ in range(50):
        loop.tick()
    weight = float(ci.last_wrenches[:, 2].sum())
    assert ci.last_wrenches[0, 2] == pytest.approx(weight / 2, rel=0.02)
    for name, share in (("LeftForce", 0.6), ("RightForce", 0.4)):
        force = ci.get_task(name)
        force.set_weight(1e-3)
        force.set_force_reference([0.0, 0.0, share * weight, 0.0, 0.0, 0.0])
    for _ in range(100):
        loop.tick()
    assert float(ci.last_wrenches[:, 2].sum()) == pytest.approx(weight, rel=1e-3)
    assert ci.last_wrenches[0, 2] == pytest.approx(0.6 * weight, rel=0.01)
    assert loop.stats.statuses == {"ok": 150}


def test_the_control_processs_rows_carry_the_force_reference() -> None:
    """The live row (control process) is the snapshot's, to the bit, with force blocks; and
    decoded on the client side the force references come back."""
    from cartesio_cli.record.layout import RowDecoder, RowEncoder, StringTable, layout_for
    from cartesio_cli.runtime.snapshot import take_snapshot

    session = Session.build(G1_TORQUE)
    loop = session.loop
    left = loop.controller.get_task("LeftForce")
    left.set_force_reference([1.0, -2.0, 200.0, 0.1, -0.2, 0.3])
    for _ in range(5):
        loop.tick()
    snapshot = take_snapshot(loop, loop.last_compute_time, (), 3.5)
    layout = layout_for(loop, snapshot)
    strings: dict[int, str] = {}
    encoder = RowEncoder(layout, StringTable(lambda code, text: strings.__setitem__(code, text)))
    expected, live = np.full(layout.width, np.nan), np.full(layout.width, np.nan)
    encoder.encode(snapshot, 3.5, expected)
    encoder.encode_live(loop, 3.5, live)
    np.testing.assert_array_equal(live, expected)
    decoded = RowDecoder(layout, strings, snapshot.joint_names).decode(live)
    np.testing.assert_array_equal(
        decoded.tasks["LeftForce"].force_reference, [1.0, -2.0, 200.0, 0.1, -0.2, 0.3]
    )
    np.testing.assert_array_equal(decoded.tasks["RightForce"].force_reference, np.zeros(6))
    assert decoded.tasks["Com"].force_reference is None
