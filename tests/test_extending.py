"""docs/extending.md's example task type (examples/tasks/midpoint.py) works end to end.

The doc shows the module verbatim; registered, the type loads from a stack like a built-in,
its Jacobian matches finite differences, it converges without disturbing a higher priority,
and every layer drives it through its point reference (handle, REPL variable, web marker,
ROS endpoints' choice, the CLI's description).
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, controller

from cartesio_cli.errors import CartesioError
from cartesio_cli.interface.handles import PointHandle
from cartesio_cli.repl.tasks import PointVar, make_task_var
from cartesio_cli.runtime.snapshot import take_snapshot
from cartesio_cli.session import Session
from cartesio_cli.stack import problem_from_dict
from cartesio_cli.stack.registry import Reference, Role, TaskType, register_task_type, task_type
from cartesio_cli.tasks.base import Task

EXAMPLE = ROOT / "examples" / "tasks" / "midpoint.py"
HANDS = ("left_rubber_hand", "right_rubber_hand")


def _example() -> Any:
    spec = importlib.util.spec_from_file_location("midpoint_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


midpoint = _example()
register_task_type(midpoint.TASK_TYPE)


def _stack(**carry: Any) -> dict[str, Any]:
    return {
        "stack": [["LeftFoot", "RightFoot"], ["Carry"], ["Postural"]],
        "LeftFoot": {"type": "Cartesian", "distal_link": "left_ankle_roll_link"},
        "RightFoot": {"type": "Cartesian", "distal_link": "right_ankle_roll_link"},
        "Carry": {
            "type": "Midpoint",
            "first_link": HANDS[0],
            "second_link": HANDS[1],
            "lambda": 0.1,
            **carry,
        },
        "Postural": {"type": "Postural", "lambda": 0.01},
        "constraints": ["JointLimits"],
        "JointLimits": {"type": "JointLimits"},
    }


def test_the_doc_shows_the_example_module_as_it_is() -> None:
    doc = (ROOT / "docs" / "extending.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, re.S)
    assert EXAMPLE.read_text() in blocks


def test_a_registered_type_loads_like_a_built_in_and_checks_its_keys() -> None:
    assert task_type("Midpoint").reference is Reference.POINT
    problem = problem_from_dict(_stack())
    assert problem.levels[1].tasks[0].params == {"first_link": HANDS[0], "second_link": HANDS[1]}
    with pytest.raises(CartesioError, match="needs 'second_link'") as info:
        problem_from_dict({"stack": [["C"]], "C": {"type": "Midpoint", "first_link": "a"}})
    assert info.value.task == "C"
    with pytest.raises(CartesioError, match="unknown key for a Midpoint task"):
        problem_from_dict(_stack(third_link="x"))
    with pytest.raises(CartesioError, match="unknown link 'nowhere'"):
        controller("g1", _stack(first_link="nowhere"))


def test_its_jacobian_matches_finite_differences() -> None:
    ctl = controller("g1", _stack())
    model, task = ctl.robot, ctl.task("Carry")
    rng = np.random.default_rng(3)
    q = pin.integrate(model.model, model.q_home, rng.normal(scale=0.3, size=model.nv))
    model.update(q)
    task.compute()
    jacobian, before = task.J.copy(), task.current_position()
    v, eps = rng.normal(size=model.nv), 1e-7
    model.update(pin.integrate(model.model, q, v * eps))
    assert np.allclose(jacobian @ v, (task.current_position() - before) / eps, atol=1e-5)


def test_it_converges_below_the_feet_and_every_layer_sees_a_point() -> None:
    stack = {**_stack(), "robot": str(ROOT / "robots" / "g1.yaml")}
    session = Session.build(problem_from_dict(stack))
    ci = session.controller
    handle = ci.get_task("Carry")
    assert isinstance(handle, PointHandle) and handle.kind == "Midpoint"
    feet = {f: ci.robot.frame_pose(f) for f in ("left_ankle_roll_link", "right_ankle_roll_link")}
    target = handle.get_current_position() + [0.05, 0.0, 0.10]
    handle.set_position_reference(target)
    for _ in range(3000):
        session.step()
        for link, pose in feet.items():
            moved = ci.robot.frame_pose(link).translation - pose.translation
            assert np.linalg.norm(moved) < 1e-6, link
    assert np.linalg.norm(handle.get_current_position() - target) < 1e-4
    assert ci.get_task_types()["Carry"] == "Midpoint"
    snapshot = take_snapshot(session.loop, 0.0).tasks["Carry"]
    assert snapshot.reference_kind.moves_in_space and snapshot.reference_kind.position_only
    pytest.importorskip("rcl_interfaces", reason="the ROS 2 wheels are not installed")
    from cartesio_cli.ros.parameters import task_properties

    assert task_properties(snapshot) == ("active", "lambda", "weight", "control_mode")

    class Proxy:  # what a REPL client sees of the task: its name and type
        name = "Carry"
        kind = "Midpoint"

    assert isinstance(make_task_var(Proxy(), None), PointVar)
    session.close()


def test_a_class_that_misses_its_references_protocol_is_refused() -> None:
    class Blind(Task):  # a point reference, but no current_position()
        kind = "BlindPoint"
        full_size = 3

        def compute(self) -> None: ...

    register_task_type(TaskType("BlindPoint", Role.TASK, Reference.POINT, Blind))
    with pytest.raises(CartesioError, match="does not implement PointReferenced"):
        controller("g1", {"stack": [["B"]], "B": {"type": "BlindPoint"}})


def test_a_plugin_that_fails_to_import_is_named() -> None:
    from cartesio_cli.stack import registry

    registry._plugin_targets()["Broken"] = "no_such_module:TASK_TYPE"
    try:
        with pytest.raises(CartesioError, match="task type 'Broken'.*failed to load"):
            problem_from_dict({"stack": [["B"]], "B": {"type": "Broken"}})
    finally:
        del registry._plugin_targets()["Broken"]


def test_the_example_path_exists() -> None:
    assert Path(EXAMPLE).is_file()


def test_every_built_in_type_and_key_is_in_the_stack_format_doc() -> None:
    from cartesio_cli.stack.registry import BUILTIN

    doc = (ROOT / "docs" / "stack-format.md").read_text()
    for name in BUILTIN:
        assert f"**{name}**" in doc, name
        for key in task_type(name).keys:
            assert f"`{key}`" in doc, f"{name}: {key}"
