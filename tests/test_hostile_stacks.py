"""Any stack file gets an answer: accepted, or ``error: FILE[:LINE]: ...`` — fast, bounded.

The files that once crashed, hung or were wrongly accepted are checked one by one (with
``cartesio check`` in a subprocess, timed and its memory measured); then hypothesis mutates
the shipped stacks (values, keys, structure and raw bytes) and every mutant must load into a
controller or be refused with a :class:`CartesioError` — never another exception.
"""

from __future__ import annotations

import contextlib
import copy
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cartesio_cli.controllers.ik import IkController
from cartesio_cli.errors import CartesioError
from cartesio_cli.feedback.base import build_modules
from cartesio_cli.stack.loader import load_problem

MUTANTS = int(os.environ.get("CARTESIO_CAMPAIGN_STACKS", "300"))
CHECK_SECONDS = 2.0
CHECK_MEGABYTES = 200
# Runs `cartesio check` and reports its peak memory (VmHWM, kB) on stderr's last line. (Not
# ru_maxrss: Linux carries it over exec from the forking parent, a big pytest process.)
CHECK = """
import sys
from cartesio_cli.cli import main
try:
    main()
finally:
    peak = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
    print(f"maxrss {peak}", file=sys.stderr)
"""


def check(path: Path) -> tuple[int, str, float, float]:
    """``cartesio check PATH --robot panda``: exit code, last error line, seconds, MB."""
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", CHECK, "check", str(path), "--robot", "panda"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=path.parent,
    )
    seconds = time.monotonic() - started
    lines = done.stderr.strip().splitlines()
    megabytes = int(lines[-1].split()[1]) / 1024 if lines and lines[-1].startswith("maxrss") else 0
    errors = [line for line in lines if line.startswith("error:")]
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    return done.returncode, errors[-1] if errors else "", seconds, megabytes


def _bomb(where: str) -> str:
    laughs = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    tasks = {
        "value": "stack: [[P]]\nP: {type: Postural, lambda: *i}\n",
        "weight": "stack: [[P]]\nP: {type: Postural, weight: *i}\n",
        "indices": "stack: [[H]]\nH: {type: Cartesian, distal_link: panda_hand, indices: *i}\n",
        "stack": "stack: *i\nP: {type: Postural}\n",
    }
    return laughs + tasks[where]


CASES: dict[str, tuple[bytes, str]] = {
    "latin-1 comment": (b"# caf\xe9\nstack: [[P]]\nP: {type: Postural}\n", ":1: not UTF-8 text"),
    "utf-16 with bom": ("stack: [[P]]\n".encode("utf-16"), "is UTF-16: save it as UTF-8"),
    "random bytes": (bytes(range(256)) * 16, "not UTF-8 text"),
    "nested 3000": (("a: " + "[" * 3000 + "]" * 3000 + "\n").encode(), "nested deeper than 64"),
    "nested 5000 blocks": (
        "".join(f"{' ' * i}k{i}:\n" for i in range(400)).encode(),
        "nested deeper than 64",
    ),
    "targets entry a list": (
        b"stack: [[P]]\nP: {type: Postural}\ntargets: {P: [1, 2]}\n",
        "target of 'P': expected a mapping",
    ),
    "bomb in a value": (_bomb("value").encode(), "alias bomb"),
    "bomb in a weight": (_bomb("weight").encode(), "alias bomb"),
    "bomb in indices": (_bomb("indices").encode(), "alias bomb"),
    "bomb as the stack": (_bomb("stack").encode(), "alias bomb"),
    "5 MB of unused tasks": (
        b"stack: [[P]]\nP: {type: Postural}\n"
        + b"".join(b"U%d: {type: Postural}\n" % i for i in range(120_000))
        + b"# "
        + b"x" * 2_000_000,
        "too large",
    ),
    "limits of booleans": (
        b"stack: [[P]]\nconstraints: [L]\nP: {type: Postural}\n"
        b"L: {type: JointLimits, limits: {panda_joint1: [false, true]}}\n",
        "expected [min, max]",
    ),
    "two tasks, one name": (
        b"stack: [[P, Q]]\nP: {type: Postural, name: X}\nQ: {type: Postural, name: X}\n",
        "name 'X' is also task 'P''s name",
    ),
    "stacked and a constraint": (
        b"stack: [[P]]\nconstraints: [P]\nP: {type: Postural}\n",
        "both in the stack and under 'constraints'",
    ),
    "an empty name": (b"stack: [[P]]\nP: {type: Postural, name: ''}\n", "expected a name"),
    "not a ROS name": (
        b"stack: [[P]]\nP: {type: Postural, name: 'my task'}\n",
        "(a ROS 2 name)",
    ),
    "regularization as a string": (
        b"stack: [[P]]\nP: {type: Postural}\nsolver_options: {regularization: '1e-6'}\n",
        "expected a finite number, got '1e-6'",
    ),
    "lambda 1e300": (b"stack: [[P]]\nP: {type: Postural, lambda: 1e300}\n", "expected a number in"),
    "infinite velocity limit": (
        b"stack: [[P]]\nconstraints: [V]\nP: {type: Postural}\n"
        b"V: {type: VelocityLimits, limits: .inf}\n",
        "expected a finite positive number",
    ),
    "unknown feedback module": (
        b"stack: [[P]]\nP: {type: Postural}\nfeedback: [{type: Nope}]\n",
        "unknown module type 'Nope'",
    ),
    "an echo of 5 MB": (b"stack: [[P]]\nP: {type: " + b"x" * 200_000 + b"}\n", "unknown task type"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_a_hostile_file_is_refused_fast_with_its_line(name: str, tmp_path: Path) -> None:
    data, words = CASES[name]
    path = tmp_path / "stack.yaml"
    path.write_bytes(data)
    code, error, seconds, megabytes = check(path)
    assert code == 2 and words in error, (code, error)
    assert error.startswith(f"error: {path}"), error
    assert len(error) < 500  # quotes of the input are short
    assert seconds < CHECK_SECONDS and megabytes < CHECK_MEGABYTES, (seconds, megabytes)


def test_a_tab_after_a_colon_is_yaml(tmp_path: Path) -> None:
    path = tmp_path / "tabs.yaml"
    path.write_text("stack: [[P]]\nP:\n  type:\tPostural\n  lambda:\t0.1\n")
    assert check(path)[0] == 0


# ---------------------------------------------------------------------- mutations
SHIPPED = {
    name: yaml.safe_load((ROOT / "stacks" / f"{name}.yaml").read_text())
    for name in ("panda", "centauro", "g1")
}
ROBOTS = {name: robot(name) for name in SHIPPED}
HOSTILE = st.sampled_from(
    [None, "", "\x00", "x" * 10_000, 0, -1, 1e300, -1e300, float("nan"), float("inf"), True,
     10**400, [], {}, [[]], [None], {"": None}, "world", "panda_link99", [1, 2, 3], 1e-300]
) | st.text(max_size=12) | st.integers() | st.floats()  # fmt: skip


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    paths = [prefix]
    if isinstance(data, dict):
        for key, value in data.items():
            paths += _paths(value, (*prefix, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            paths += _paths(value, (*prefix, i))
    return paths


@st.composite
def mutants(draw: Any) -> tuple[str, Any]:
    """A shipped stack with a few values replaced, keys dropped or added."""
    name = draw(st.sampled_from(sorted(SHIPPED)))
    data = copy.deepcopy(SHIPPED[name])
    data["robot"] = str(ROOT / "robots" / f"{name}.yaml")
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_paths(data)[1:]))
        parent: Any = data
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "drop", "add"]))
        if action == "drop" and isinstance(parent, dict):
            parent.pop(path[-1], None)
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(HOSTILE)
        else:
            parent[path[-1]] = draw(HOSTILE)
    return name, data


@settings(
    max_examples=MUTANTS,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
    database=None,
)
@given(mutants())
def test_a_mutated_stack_builds_or_is_refused_with_a_clear_error(mutant: tuple[str, Any]) -> None:
    name, data = mutant
    folder = Path(os.environ.get("TMPDIR", "/tmp"))
    path = folder / f"cartesio-mutant-{os.getpid()}.yaml"
    try:
        path.write_text(yaml.safe_dump(data, allow_unicode=True))
    except (ValueError, yaml.YAMLError):
        return  # not writable as YAML (e.g. a NUL in a key): nothing to read
    started = time.monotonic()
    try:
        problem = load_problem(path)
        controller = IkController(ROBOTS[name], problem)
        build_modules(problem.feedback, controller, path)
    except CartesioError as exc:
        message = exc.format()
        assert message.startswith(str(path)) or "task '" in message or "key '" in message, message
        assert len(message) < 2000, message[:200]
    assert time.monotonic() - started < CHECK_SECONDS


@settings(max_examples=MUTANTS // 3, deadline=None, derandomize=True, database=None)
@given(st.binary(max_size=400), st.integers(0, 4000))
def test_bytes_spliced_into_a_stack_never_crash_the_loader(junk: bytes, at: int) -> None:
    text = (ROOT / "stacks" / "panda.yaml").read_bytes()
    at = min(at, len(text))
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"cartesio-spliced-{os.getpid()}.yaml"
    path.write_bytes(text[:at] + junk + text[at:])
    with contextlib.suppress(CartesioError):
        load_problem(path)
