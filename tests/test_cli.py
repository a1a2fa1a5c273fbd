"""The CLI shell itself: discovery, help, and error-to-exit-code mapping."""

from __future__ import annotations

import subprocess
import sys

import pytest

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


def _help(capsys, *argv: str) -> str:
    try:
        main([*argv, "--help"])
    except SystemExit as exc:
        assert exc.code == 0
    return capsys.readouterr().out


def test_one_parser_serves_every_call_and_follows_the_robots_folder(tmp_path, monkeypatch, capsys):
    """main() builds the parser once per process (embody.cli._parser); what it takes from outside, the
    robots that --robot's help names, still follows EMBODY_ROBOTS_DIR."""
    from embody.cli import _parser
    from embody.robot import robot_help

    assert "op3" in _help(capsys, "validate")
    assert _parser(robot_help()) is _parser(robot_help())  # built once, not per call
    (tmp_path / "mybot.yaml").write_text("name: mybot\n")
    monkeypatch.setenv("EMBODY_ROBOTS_DIR", str(tmp_path))
    shown = " ".join(_help(capsys, "validate").split())  # help wraps to the terminal's width
    assert "robot name (mybot) or YAML path" in shown
    monkeypatch.delenv("EMBODY_ROBOTS_DIR")
    assert "mybot" not in _help(capsys, "validate")
    # a usage error leaves the shared parser as it was: the next command parses as usual
    with pytest.raises(SystemExit) as exc:
        main(["robot", "op3", "--no-such-flag"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --no-such-flag" in capsys.readouterr().err
    assert main(["robot", "op3", "--json"]) == 0 and '"name": "op3"' in capsys.readouterr().out
