"""Real-time scheduling of the streaming process: granted where permitted, a clear line where not,
and never inherited by the emulator. Runs the CLI in a child process so pytest itself stays normal."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from embody.robot import load_robot
from embody.stream.realtime import request_realtime
from embody.trajectory import Trajectory, save_trajectory

pytestmark = pytest.mark.realtime  # SCHED_FIFO and a real-time stream: alone, after the parallel pass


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


@pytest.mark.slow  # real time: the CLI and the emulator each in its own process
@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root here")
def test_cli_streams_under_sched_fifo(tmp_path):
    robot = load_robot("op3")
    t = np.arange(30) / robot.rate_hz
    pos = np.tile(robot.rest, (len(t), 1))
    pos[:, 0] = 0.2 * np.sin(2 * np.pi * t)
    traj = save_trajectory(Trajectory(robot.joint_names, pos, robot.rate_hz), tmp_path / "t.npz")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "embody",
            "stream",
            str(traj),
            "--robot",
            "op3",
            "--port",
            "sim",
            "--realtime",
            "30",
            "--no-soft-start",
            "--unvalidated",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "scheduling: SCHED_FIFO priority 30, memory locked; emulator real-time too" in proc.stderr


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
