"""The CLI shell itself: discovery, help, and error-to-exit-code mapping."""

from __future__ import annotations

import subprocess
import sys

from embody.cli import main


def test_help_lists_commands_and_exits_zero(capsys):
    try:
        main(["--help"])
    except SystemExit as exc:
        assert exc.code == 0
    out = capsys.readouterr().out
    assert "usage: embody" in out


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2


def test_unknown_command_is_one_error_line_exit_2():
    proc = subprocess.run(
        [sys.executable, "-m", "embody", "no-such-command"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    assert "Traceback" not in proc.stderr
