"""The REPL: a scripted terminal session on panda.yaml, and its helpers in process."""

from __future__ import annotations

import ast
import io
import os
import re
import sys
import time
import types
from collections.abc import Iterator
from contextlib import redirect_stderr, redirect_stdout
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, robot

from cartesio_cli.client.connection import Link, local_link, open_link
from cartesio_cli.errors import CartesioError
from cartesio_cli.repl.console import Console, one_line
from cartesio_cli.repl.namespace import banner, build_namespace, variable_name
from cartesio_cli.repl.poses import Pose, as_se3, offset_pose
from cartesio_cli.repl.tasks import PoseTaskVar, PosturalVar

pexpect = pytest.importorskip("pexpect")

PROMPT = "cartesio> "
FLOAT_LIST = r"\[[-+0-9.e, ]+\]"


class Repl:
    """A REPL in a pseudo-terminal, driven line by line."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "CARTESIO_HISTORY": "", "TERM": "xterm", "COLUMNS": "120"}
        self.child = pexpect.spawn(
            sys.executable,
            ["-m", "cartesio_cli.repl", *args],
            cwd=str(ROOT),
            env=env,
            encoding="utf-8",
            timeout=60,
            dimensions=(50, 120),
        )
        self.child.delaybeforesend = None
        self.child.expect_exact(PROMPT)
        self.banner = self.child.before

    def run(self, line: str, timeout: float = 30) -> str:
        """Type a line, return what it printed (without the echo)."""
        self.child.sendline(line)
        self.child.expect_exact(PROMPT, timeout=timeout)
        out = self.child.before.replace("\r", "")
        out = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out)
        return out.split("\n", 1)[1].strip() if "\n" in out else ""

    def value(self, expression: str) -> Any:
        """Evaluate an expression in the REPL and parse its printed Python literal."""
        return ast.literal_eval(self.run(f"print(repr({expression}))"))

    def close(self) -> int:
        self.child.sendeof()
        self.child.expect(pexpect.EOF, timeout=20)
        self.child.close()
        return int(self.child.exitstatus or 0)


@pytest.fixture(scope="module")
def repl() -> Iterator[Repl]:
    session = Repl("stacks/panda.yaml")
    yield session
    assert session.close() == 0


def _fk(q: list[float], distal: str, base: str) -> pin.SE3:
    model = robot("panda")
    model.update(np.asarray(q))
    return model.pose(model.frame_id(distal), model.frame_id(base))


def test_terminal_session_moves_a_task_changes_its_base_link_and_reads_back_poses(
    repl: Repl,
) -> None:
    assert "tasks: EndEffector (Cartesian), Postural (Postural)" in repl.banner
    start = np.array(repl.value("EndEffector.pose.xyz.tolist()"))
    # A relative move in 1.5 s; the prompt returns at once, and answers while the robot moves.
    shown = repl.run("EndEffector.move(dz=-0.1, t=1.5)")
    assert re.fullmatch(r"Pose\(xyz=\[.*\], rpy=\[.*\] in panda_link0\)", shown), shown
    began = time.monotonic()
    assert repl.value("EndEffector.state") == "reaching"
    assert time.monotonic() - began < 1.0
    assert repl.value("EndEffector.wait(10)") is True
    moved = np.array(repl.value("EndEffector.pose.xyz.tolist()"))
    assert np.allclose(moved - start, [0.0, 0.0, -0.1], atol=1e-3)
    # The pose the REPL reports is the controller's: forward kinematics of its joint state.
    q = repl.value("state().q.tolist()")
    assert np.allclose(_fk(q, "panda_hand_tcp", "panda_link0").translation, moved, atol=1e-6)

    # Change the base link: the pose is re-expressed, the robot does not move.
    assert repl.run("EndEffector.base_link = 'panda_link1'") == ""
    assert repl.value("EndEffector.base_link") == "panda_link1"
    in_link1 = np.array(repl.value("EndEffector.pose.matrix.tolist()"))
    q_after = repl.value("state().q.tolist()")
    assert np.allclose(q_after, q, atol=1e-6)
    assert np.allclose(
        _fk(q_after, "panda_hand_tcp", "panda_link1").homogeneous, in_link1, atol=1e-6
    )
    # Moves are now in the new base link, and the reference follows.
    repl.run("EndEffector.move(dx=0.05, t=0.5, wait=True)")
    final = np.array(repl.value("EndEffector.pose.matrix.tolist()"))
    reference = np.array(repl.value("EndEffector.ref.matrix.tolist()"))
    q_final = repl.value("state().q.tolist()")
    assert np.allclose(final[:3, 3] - in_link1[:3, 3], [0.05, 0.0, 0.0], atol=1e-3)
    assert np.allclose(reference, final, atol=1e-3)
    assert np.allclose(_fk(q_final, "panda_hand_tcp", "panda_link1").homogeneous, final, atol=1e-6)
    assert "panda_link1" in repl.run("status()")


def test_terminal_errors_are_one_line_and_the_session_goes_on(repl: Repl) -> None:
    cases = {
        "EndEffector.goto(x=float('nan'))": (
            r"error: task 'EndEffector', key 'pose': pose position\[0\] must be a finite number"
        ),
        "EndEffector.base_link = 'panda_lnk3'": r"error: task 'EndEffector': unknown base link",
        "EndEffector.bse_link = 'x'": r"AttributeError: EndEffector has no setting 'bse_link'",
        "undefined_thing": r"NameError: name 'undefined_thing' is not defined",
        "def broken(:": r"SyntaxError: invalid syntax",
        "EndEffector.jog(vz=1, t=-1)": r"error: task 'EndEffector': jog time must be positive",
    }
    for line, expected in cases.items():
        out = repl.run(line)
        assert re.match(expected, out), (line, out)
        assert "\n" not in out and "Traceback" not in out, out
    assert repl.value("1 + 1") == 2


def test_tab_completes_task_variables_and_helpers(repl: Repl) -> None:
    child = repl.child
    child.send("EndEff\t")
    child.expect_exact("EndEffector")
    child.send(".mo\t\t")
    child.expect("mode +EndEffector.move")
    child.sendcontrol("u")
    child.sendline("")
    child.expect_exact(PROMPT)


# --------------------------------------------------------------------------- in process
@pytest.fixture(scope="module")
def link() -> Iterator[Link]:
    with local_link(ROOT / "stacks" / "panda.yaml") as running:
        yield running


@pytest.fixture(scope="module")
def names(link: Link) -> dict[str, Any]:
    return build_namespace(link.client("repl"), {"runner": link.runner})


def _push(namespace: dict[str, Any], line: str) -> str:
    console = Console(namespace)
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        console.push(line)
    return out.getvalue() + err.getvalue()


def test_namespace_has_one_variable_per_task_and_the_helpers(names: dict[str, Any]) -> None:
    assert isinstance(names["EndEffector"], PoseTaskVar)
    assert isinstance(names["Postural"], PosturalVar)
    for helper in ("status", "stop", "reset", "wait", "state", "commands", "keys", "client"):
        assert helper in names
    assert "move" in dir(names["EndEffector"]) and "set_pose_reference" in dir(names["EndEffector"])
    assert "try: EndEffector.pose" in banner("panda", names)
    assert variable_name("left-arm", set()) == "left_arm"
    assert variable_name("status", {"status"}) == "status_task"
    assert variable_name("1st", set()) == "task_1st"


def test_jog_runs_in_the_background_and_restores_position_mode(names: dict[str, Any]) -> None:
    ee = names["EndEffector"]
    start = ee.xyz
    ee.jog(vy=0.05, t=0.3)
    assert ee.mode == "velocity"
    ee._jog.join(5.0)
    assert ee.mode == "position" and ee.state == "online"
    moved = ee.xyz - start
    # 0.05 m/s for 0.3 s, plus the TTL and braking at most (less if a loaded machine delays
    # a resend past the TTL: the task then pauses, as a jog should).
    assert 0.003 < moved[1] < 0.05 * (0.3 + 0.1 + 0.1) and np.allclose(moved[[0, 2]], 0, atol=1e-6)


def test_postural_helpers_and_waypoints(names: dict[str, Any]) -> None:
    posture = names["Postural"]
    before = posture.posture["panda_joint1"]
    posture.move(panda_joint1=0.1)
    assert posture.posture["panda_joint1"] == pytest.approx(before + 0.1)
    assert set(posture.current) == set(posture.joints)
    with pytest.raises(CartesioError, match="unknown joint 'panda_jont1'"):
        posture.move(panda_jont1=0.1)
    ee = names["EndEffector"]
    ref = ee.ref.xyz
    ee.waypoints((0.3, ref + [0, 0, 0.02]), (0.6, ref), wait=True)
    assert np.allclose(ee.ref.xyz, ref, atol=1e-6)


def test_console_errors_print_one_line(names: dict[str, Any]) -> None:
    out = _push(names, "EndEffector.mode = 'fast'")
    assert out.startswith(
        "error: task 'EndEffector', key 'mode': control mode must be one of position, velocity, "
        "disabled, got 'fast'"
    ), out
    assert out.count("\n") == 1
    assert _push(names, "tb()").count("Traceback") == 1
    assert one_line(KeyboardInterrupt()) == "interrupted"
    assert one_line(ValueError("a\nb")) == "ValueError: a b"


def test_obstacles_and_the_safety_table_from_the_prompt(names: dict[str, Any]) -> None:
    # local_link: the loop in a control process of its own, the prompt a client of it
    out = _push(names, 'obstacle("ball", "sphere", at=[0.5, 0.0, 0.3], radius=np.float64(0.05))')
    assert out == "", out
    assert _push(names, 'move_obstacle("ball", [0.5, 0.1, 0.3])') == ""
    assert [o["pose"][:3] for o in names["client"].get_safety()["obstacles"]] == [[0.5, 0.1, 0.3]]
    table = _push(names, "safety()")
    assert "no safety rule acts" in table and "ball" in table and "sphere" in table, table
    assert "unknown obstacle 'bal'" in _push(names, 'remove_obstacle("bal")')
    assert _push(names, 'remove_obstacle("ball")') == ""
    assert not names["client"].get_safety()["obstacles"]


def test_pose_parsing() -> None:
    here = pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), np.array([1.0, 2.0, 3.0]))
    assert np.allclose(as_se3([0, 0, 1], here, "T").rotation, here.rotation)
    assert np.allclose(as_se3([0, 0, 1, 0, 0, 0], here, "T").rotation, np.eye(3))
    assert np.allclose(as_se3([0, 0, 1, 0, 0, 0, 1], here, "T").translation, [0, 0, 1])
    assert np.allclose(as_se3(Pose(here), here, "T").homogeneous, here.homogeneous)
    with pytest.raises(CartesioError, match="not unit"):
        as_se3([0, 0, 1, 0, 0, 0, 2], here, "T")
    with pytest.raises(CartesioError, match="shape"):
        as_se3([1, 2], here, "T")
    local = offset_pose(here, (0.1, 0, 0), (0, 0, 0), local=True)
    assert np.allclose(local.translation - here.translation, here.rotation[:, 0] * 0.1)
    assert repr(Pose(here, "base")).startswith("Pose(xyz=[+1.0000, +2.0000, +3.0000], rpy=")


def test_connect_uses_the_factory_or_says_the_ros_client_is_missing(
    link: Link, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[str] = []

    def factory(source: str) -> Any:
        seen.append(source)
        return link.client(source)

    remote = open_link(None, connect=True, factory=factory)
    names = build_namespace(remote.client("repl"))
    assert seen == ["repl"] and "EndEffector" in names
    monkeypatch.setitem(sys.modules, "cartesio_cli.ros.client", None)
    with pytest.raises(CartesioError, match=r"--connect needs the ROS 2 client"):
        open_link(None, connect=True)
    with pytest.raises(CartesioError, match="not both"):
        open_link(ROOT / "stacks" / "panda.yaml", connect=True)
    with pytest.raises(CartesioError, match="give a stack file"):
        open_link(None, connect=False)


def test_connect_builds_one_ros_client_with_the_domain_id_and_closes_it(
    link: Link, monkeypatch: pytest.MonkeyPatch
) -> None:
    made: list[Any] = []

    class FakeRosClient:
        def __init__(self, domain_id: int | None = None, timeout: float = 5.0) -> None:
            self.domain_id, self.closed = domain_id, False
            self.inner = link.client("ros")
            made.append(self)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def close(self) -> None:
            self.closed = True

    module = types.ModuleType("cartesio_cli.ros.client")
    module.RosClient = FakeRosClient  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cartesio_cli.ros.client", module)
    with open_link(None, connect=True, domain_id=42) as remote:
        assert "ROS_DOMAIN_ID=42" in remote.description
        repl_client, web_client = remote.client("repl"), remote.client("web")
        assert repl_client is web_client and made[0].domain_id == 42
        assert "EndEffector" in build_namespace(repl_client)
    assert len(made) == 1 and made[0].closed
