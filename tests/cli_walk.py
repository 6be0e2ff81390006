"""Run many ``cartesio`` command lines fast: import once, fork one child per command line.

Used by ``tests/test_cli_walk.py``: ``python tests/cli_walk.py < cases.json > results.json``.
Each case is ``{"argv": [...], "timeout": s}``; each result adds ``rc`` (``None`` when the
child was killed at its timeout), ``out`` and ``err``. Forking after the imports makes a case
cost its own work only, and a child that hangs or crashes cannot take the others with it.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from typing import Any

from cartesio_cli.cli import app
from cartesio_cli.entry import run_app


def run_case(argv: list[str], timeout: float) -> dict[str, Any]:
    """Run ``cartesio *argv`` in a forked child; its exit code and output."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        pid = os.fork()
        if pid == 0:  # the child: stdin closed, stdout/stderr to the files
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
        deadline = time.monotonic() + timeout
        rc: int | None = None
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                rc = os.waitstatus_to_exitcode(status)
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                break
            time.sleep(0.01)
        out.seek(0)
        err.seek(0)
        return {
            "argv": argv,
            "rc": rc,
            "out": out.read().decode(errors="replace")[-4000:],
            "err": err.read().decode(errors="replace")[-4000:],
        }


def main() -> None:
    cases = json.load(sys.stdin)
    results = [run_case(c["argv"], c.get("timeout", 30.0)) for c in cases]
    json.dump(results, sys.stdout)


if __name__ == "__main__":
    main()
