"""A reader that closes stdout early (``embody robot op3 --json | head``) ends the command quietly."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run_with_closed_stdout(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first byte is written, as `| head` after its lines
    try:
        return subprocess.run([sys.executable, "-m", "embody", *args], stdout=write, stderr=subprocess.PIPE,
                              text=True, env=env, timeout=120)
    finally:
        os.close(write)


def test_closed_stdout_ends_quietly_without_a_traceback():
    proc = _run_with_closed_stdout("robot", "op3", "--json")
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.stderr == "" and proc.returncode == 1
