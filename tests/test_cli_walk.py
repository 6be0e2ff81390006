"""Every ``cartesio`` sub-command, fed bad arguments, answers with one line: no traceback.

The command tree is read from the typer app, so a new command or option is walked without
editing this file: each positional file argument gets missing, directory, binary, empty,
non-UTF-8 and wrong-shape files; each option gets values of its type that are wrong (NaN,
infinity, negative, not a number, empty, a NUL byte, an output path that cannot be created).
A case passes when it exits with a user error (code 2, ``error: ...`` or a usage message)
within its timeout, with no traceback and no internal error (code 3).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer
from conftest import ROOT

from cartesio_cli.cli import app

DOMAIN_ID = 230  # apart from the ROS tests' ranges (1-100, 101-200)
#: Valid values of positional arguments, by parameter name (so one bad option is the culprit).
VALID_ARGS = {
    "stack": str(ROOT / "stacks" / "panda.yaml"),
    "file": str(ROOT / "behaviors" / "pick_box.py"),
    "bag": str(ROOT / "recordings" / "panda"),
    "a": str(ROOT / "recordings" / "panda"),
    "b": str(ROOT / "recordings" / "panda"),
    "topic": "/cartesian/solution",
    "service": "/cartesian/get_task_list",
    "request": "{}",
}
#: Options that keep a valid command short, by command.
QUICK = {
    "run": ["--duration", "0.01", "--no-record"],
    "behave": ["--backend", "kinematic", "--no-record"],
    "replay": ["--no-diff"],
    "ros list": ["--wait", "0.2", "--domain-id", str(DOMAIN_ID)],
    "ros echo": ["--timeout", "0.3", "--domain-id", str(DOMAIN_ID)],
    "ros call": ["--timeout", "0.3", "--domain-id", str(DOMAIN_ID)],
}
OUTPUT_OPTIONS = {"--video", "--snapshot", "--record", "--out", "--json", "--copy"}
#: Options whose generic bad values are valid (any text is a pattern that may match nothing).
OWN_BAD_VALUES = {"--ignore": [""], "--topic": ["", "no_such_topic"]}
BAD_NUMBERS = {
    float: ["nan", "inf", "-1", "1e400", "abc"],
    int: ["-1", "abc", "9" * 30],
}
BAD_STRINGS = ["", "bad\x00value"]
BAD_LISTS = ["=", "abc", "*=nan"]


def _leaf_commands() -> list[tuple[list[str], Any]]:
    found: list[tuple[list[str], Any]] = []

    def walk(command: Any, path: list[str]) -> None:
        subs = getattr(command, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, [*path, name])
        else:
            found.append((path, command))

    walk(typer.main.get_command(app), [])
    return found


def _bad_files(tmp: Path) -> dict[str, str]:
    directory = tmp / "a_directory"
    directory.mkdir()
    files = {
        "missing": tmp / "missing.yaml",
        "directory": directory,
        "binary": tmp / "binary.yaml",
        "empty": tmp / "empty.yaml",
        "latin1": tmp / "latin1.yaml",
        "list": tmp / "list.yaml",
    }
    files["binary"].write_bytes(bytes(range(256)) * 8)
    files["empty"].write_bytes(b"")
    files["latin1"].write_bytes(b"# caf\xe9\nstack: [[A]]\n")
    files["list"].write_text("- 1\n- 2\n")
    return {name: str(path) for name, path in files.items()}


def _cases(tmp: Path) -> list[dict[str, Any]]:
    bad_files = _bad_files(tmp)
    unwritable = str(Path(bad_files["binary"]) / "out")  # a path under a regular file
    cases: list[dict[str, Any]] = []
    replays = itertools.count()  # each replay writes a bag of its own, under tmp
    for path, command in _leaf_commands():
        name = " ".join(path)
        arguments = [p for p in command.params if not p.opts[0].startswith("-")]
        options = [p for p in command.params if p.opts[0].startswith("-")]

        def argv(
            replace: dict[str, str] | None = None,
            extra: tuple[str, ...] = (),
            path: list[str] = path,
            arguments: list[Any] = arguments,
            name: str = name,
        ) -> list[str]:
            values = {a.name: VALID_ARGS.get(a.name, "x") for a in arguments}
            values.update(replace or {})
            positional = [values[a.name] for a in arguments]
            quick = QUICK.get(name, [])
            if name == "replay" and "--out" not in extra:
                quick = [*quick, "--out", str(tmp / f"replay-{next(replays)}")]
            return [*path, *positional, *quick, *extra]

        cases.append({"argv": [*path, "--no-such-option"], "why": "unknown option"})
        for argument in arguments:
            kind = argument.type_descriptor.annotation
            bad = bad_files.values() if "Path" in str(kind) else [*BAD_STRINGS, "/" * 300]
            for value in bad:
                cases.append({"argv": argv({argument.name: value}), "why": argument.name})
        for option in options:
            if getattr(option, "is_flag", False):
                continue
            kind = str(option.type_descriptor.annotation)
            flag = option.opts[0]
            if flag in OWN_BAD_VALUES:
                values = OWN_BAD_VALUES[flag]
            elif "float" in kind:
                values = BAD_NUMBERS[float]
            elif "int" in kind:
                values = BAD_NUMBERS[int]
            elif "list" in kind:
                values = BAD_LISTS
            elif "Path" in kind:
                values = [unwritable] if flag in OUTPUT_OPTIONS else list(bad_files.values())[:3]
            else:
                values = BAD_STRINGS
            for value in values:
                cases.append({"argv": argv(extra=(flag, value)), "why": flag})
    return cases


def _verdict(case: dict[str, Any]) -> str | None:
    """Why a case is a defect, or None."""
    text = case["out"] + case["err"]
    if case["rc"] is None:
        return "did not answer within its timeout (accepted a bad value?)"
    if "Traceback" in text:
        return "printed a traceback"
    if case["rc"] == 3:
        return "internal error"
    if case["rc"] == 0:
        return "accepted the bad value"
    if case["rc"] != 2:
        return f"exit code {case['rc']}"
    if not any(marker in text for marker in ("error:", "Error", "Usage:")):
        return "no error message"
    return None


def test_no_subcommand_ends_in_a_traceback(tmp_path: Path) -> None:
    cases = _cases(tmp_path)
    assert len(cases) > 100  # every command of the tree was walked
    for case in cases:
        case["timeout"] = 30.0
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(DOMAIN_ID),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOG_DIR": str(tmp_path / "ros-log"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"),
        "CARTESIO_DEBUG": "",
    }
    done = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "cli_walk.py")],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(done.stdout)
    slowest = sorted(results, key=lambda r: -r["seconds"])[:15]
    print("slowest cases:", *(f"{r['seconds']:.1f}s {r['argv']}" for r in slowest), sep="\n")
    defects = []
    for case, result in zip(cases, results, strict=True):
        why = _verdict(result)
        if why is not None:
            tail = (result["err"] or result["out"]).strip().splitlines()[-3:]
            defects.append(f"cartesio {result['argv']!r} ({case['why']}): {why}: {tail}")
    assert not defects, f"{len(defects)} of {len(cases)} cases:\n" + "\n".join(defects)


BROKEN_PROGRAM = """
import typer
from cartesio_cli.entry import run_app

app = typer.Typer()


@app.command()
def check(stack: str) -> None:
    {}["EE"]  # a bug: an exception that is not a CartesioError


run_app(app, "cartesio")
"""


@pytest.mark.parametrize("debug", ["none", "flag", "env"])
def test_an_internal_error_is_one_line_unless_debugging(debug: str) -> None:
    argv = [sys.executable, "-c", BROKEN_PROGRAM, "stacks/x.yaml"]
    env = {**os.environ, "CARTESIO_DEBUG": "1" if debug == "env" else ""}
    if debug == "flag":
        argv.append("--debug")
    done = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=60)
    if debug == "none":
        assert done.returncode == 3
        assert done.stderr.startswith(
            "error: cartesio stacks/x.yaml: internal error: KeyError: 'EE' (at <string>:"
        ), done.stderr
        assert "Traceback" not in done.stderr and len(done.stderr.splitlines()) == 1
        assert "--debug" in done.stderr
    else:
        assert done.returncode != 0
        assert "Traceback" in done.stderr and "KeyError: 'EE'" in done.stderr
