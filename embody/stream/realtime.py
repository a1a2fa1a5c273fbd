"""Real-time scheduling for the streaming process, so each 30 Hz tick wakes on time on a busy computer.

The loop sleeps to absolute deadlines and never spins, so it is only as punctual as the kernel's
wake-up. On a small robot computer that also runs the retargeter, audio or a browser, an ordinary
process can wait tens of milliseconds for a core (see docs/BENCHMARKS.md, "realtime"). ``SCHED_FIFO``
puts the streamer ahead of every normal task, and locking its memory keeps page faults out of the
loop. Both need root, CAP_SYS_NICE / CAP_IPC_LOCK, or an ``rtprio``/``memlock`` limit in
``/etc/security/limits.conf``; without them the request is refused and the stream runs as before.
A real-time streamer cannot starve the machine: between ticks it sleeps in ``clock_nanosleep`` and
waits for replies in ``select()``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_MCL_CURRENT, _MCL_FUTURE = 1, 2


def lock_memory() -> str:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``; returns what happened in a few words."""
    name = ctypes.util.find_library("c")
    if name is None:
        return "memory not locked (no libc found)"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return f"memory not locked ({os.strerror(ctypes.get_errno())})"
    return "memory locked"


def request_realtime(priority: int = 50, pid: int = 0, lock: bool = True) -> tuple[bool, str]:
    """Put process ``pid`` (0 = this one) under SCHED_FIFO at ``priority`` (1..99).

    Returns (granted, one-line description). Never raises for a refusal: the caller prints the line
    and the stream goes on at normal priority. Memory is locked only for this process.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"real-time priority must be 1..99, got {priority}")
    if not hasattr(os, "sched_setscheduler"):
        return False, "real-time scheduling not available on this platform"
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return False, (
            "SCHED_FIFO refused (needs root, CAP_SYS_NICE or an rtprio limit); running at normal priority"
        )
    except OSError as exc:
        return False, f"SCHED_FIFO refused ({exc.strerror}); running at normal priority"
    memory = lock_memory() if lock and pid == 0 else "memory not locked"
    return True, f"SCHED_FIFO priority {priority}, {memory}"


def reset_scheduling(pid: int = 0) -> None:
    """Back to SCHED_OTHER (used by benchmarks that compare both in one process)."""
    if hasattr(os, "sched_setscheduler"):
        os.sched_setscheduler(pid, os.SCHED_OTHER, os.sched_param(0))
