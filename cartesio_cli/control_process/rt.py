"""Real-time settings of the control process: a CPU of its own, SCHED_FIFO, locked memory.

Each one is asked for, and when the OS refuses (no CAP_SYS_NICE, no rtprio limit, a CPU that
does not exist), the refusal is reported and the process runs without it: a laptop still
runs, a robot PC set up for real time gets it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class RealtimeOptions:
    """``cpu``: pin the process to this CPU; ``priority``: SCHED_FIFO priority (1-99);
    ``lock_memory``: mlockall (no page faults once running)."""

    cpu: int | None = None
    priority: int | None = None
    lock_memory: bool = False


def apply(options: RealtimeOptions) -> list[str]:
    """Apply what the OS allows; one line per setting saying what happened."""
    report: list[str] = []
    if options.cpu is not None:
        try:
            os.sched_setaffinity(0, {options.cpu})
            report.append(f"pinned to CPU {options.cpu}")
        except (OSError, ValueError) as exc:
            report.append(f"could not pin to CPU {options.cpu} ({exc}): running on any CPU")
    if options.priority is not None:
        if not 1 <= options.priority <= 99:
            report.append(f"--rt-priority {options.priority} is not in 1-99: SCHED_OTHER")
        else:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.priority))
                report.append(f"SCHED_FIFO priority {options.priority}")
            except OSError as exc:
                report.append(
                    f"the OS refused SCHED_FIFO ({exc.strerror}; it needs CAP_SYS_NICE or an "
                    "rtprio limit in /etc/security/limits.conf): running SCHED_OTHER"
                )
    if options.lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report.append("memory locked")
        else:
            error = os.strerror(ctypes.get_errno())
            report.append(f"the OS refused to lock memory ({error}; see ulimit -l): unlocked")
    return report


def die_with_parent() -> None:
    """Ask the kernel to send SIGTERM to this process when its parent ends (Linux)."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    pr_set_pdeathsig, sigterm = 1, 15
    libc.prctl(pr_set_pdeathsig, sigterm, 0, 0, 0)
