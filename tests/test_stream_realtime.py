"""Real-time scheduling of the streaming process: granted where permitted, a clear line where not,
and never inherited by the emulator. Runs the CLI in a child process so pytest itself stays normal."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from embody.stream.realtime import request_realtime

pytestmark = pytest.mark.realtime  # SCHED_FIFO and a real-time stream: ahead of the parallel pass's CPU


def test_refusal_is_reported_not_raised():
    granted, line = request_realtime(10, pid=2**22 + 12345)  # no such process
    assert not granted and "refused" in line and "normal priority" in line
    with pytest.raises(ValueError, match="1..99"):
        request_realtime(0)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no POSIX real-time scheduling")
def test_child_gets_sched_fifo_when_permitted():
    code = (
        "import os; from embody.stream.realtime import request_realtime\n"
        "ok, line = request_realtime(20, lock=False)\n"
        "print(ok, os.sched_getscheduler(0) == os.SCHED_FIFO, line)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    granted, is_fifo = out.split()[:2]
    assert granted == is_fifo  # granted exactly when the kernel says so
    if os.geteuid() == 0:
        assert granted == "True" and "SCHED_FIFO priority 20" in out


# The CLI streaming under SCHED_FIFO (memory locked, the emulator real-time too) is
# test_sim_servos_cli.py::test_stream_realtime_makes_the_emulators_server_thread_real_time: one
# real-time stream checks both the streamer's line and the emulator's server thread.


def test_cli_refuses_a_bad_priority(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "embody",
            "stream",
            str(tmp_path / "t.npz"),
            "--robot",
            "op3",
            "--port",
            "sim",
            "--realtime",
            "0",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and proc.stderr.strip() == "error: --realtime priority must be 1..99, got 0"
