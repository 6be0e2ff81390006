"""Run many ``cartesio`` command lines fast: import once, fork one child per command line.

Used by ``tests/test_cli_walk.py``: ``python tests/cli_walk.py < cases.json > results.json``.
Each case is ``{"argv": [...], "timeout": s}``; each result adds ``rc`` (``None`` when the
child was killed at its timeout), ``seconds``, ``out`` and ``err``. Forking after the imports
makes a case cost its own work only, and a child that hangs or crashes cannot take the others
with it; two children run at a time.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from typing import Any

import cartesio_cli.record.diff
import cartesio_cli.record.plot
import cartesio_cli.replay  # noqa: F401 - imported once here, not in every child
from cartesio_cli.cli import app
from cartesio_cli.entry import run_app


def start_case(argv: list[str]) -> tuple[int, Any, Any]:
    """Fork a child running ``cartesio *argv``: (pid, stdout file, stderr file)."""
    out = tempfile.TemporaryFile()  # noqa: SIM115 - closed by finish_case
    err = tempfile.TemporaryFile()  # noqa: SIM115
    pid = os.fork()
    if pid == 0:  # the child: stdin empty, stdout/stderr to the files
        try:
            devnull = os.open(os.devnull, os.O_RDONLY)
            os.dup2(devnull, 0)
            os.dup2(out.fileno(), 1)
            os.dup2(err.fileno(), 2)
            sys.stdin = open(0)  # noqa: SIM115 - the child exits right after
            run_app(app, "cartesio", argv)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:  # noqa: BLE001 - run_app must not let anything out
            import traceback

            traceback.print_exc()
            code = 99
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return pid, out, err


def finish_case(argv: list[str], out: Any, err: Any, rc: int | None, took: float) -> dict[str, Any]:
    """The result of a finished (or killed: ``rc`` None) child."""
    out.seek(0)
    err.seek(0)
    result = {
        "argv": argv,
        "rc": rc,
        "seconds": round(took, 2),
        "out": out.read().decode(errors="replace")[-4000:],
        "err": err.read().decode(errors="replace")[-4000:],
    }
    out.close()
    err.close()
    return result


def run_cases(cases: list[dict[str, Any]], parallel: int = 2) -> list[dict[str, Any]]:
    """Run every case, ``parallel`` children at a time; results in the cases' order."""
    results: list[dict[str, Any] | None] = [None] * len(cases)
    running: dict[int, tuple[int, list[str], Any, Any, float, float]] = {}
    pending = list(enumerate(cases))
    while pending or running:
        while pending and len(running) < parallel:
            index, case = pending.pop(0)
            pid, out, err = start_case(case["argv"])
            started = time.monotonic()
            running[pid] = (index, case["argv"], out, err, started, case.get("timeout", 30.0))
        for pid, (index, argv, out, err, started, timeout) in list(running.items()):
            done, status = os.waitpid(pid, os.WNOHANG)
            took = time.monotonic() - started
            if done:
                rc: int | None = os.waitstatus_to_exitcode(status)
            elif took > timeout:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                rc = None
            else:
                continue
            results[index] = finish_case(argv, out, err, rc, took)
            del running[pid]
        time.sleep(0.005)
    return [r for r in results if r is not None]


def main() -> None:
    cases = json.load(sys.stdin)
    json.dump(run_cases(cases), sys.stdout)


if __name__ == "__main__":
    main()
