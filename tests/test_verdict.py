"""The validation verdict: `embody stream` plays only what `embody validate` passed for this robot.

Checked from the emulator's own record: a refused trajectory puts no Goal_Position on the bus.
"""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest

from embody import verdict
from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("sim.servos.runner")

ROBOT = load_robot("op3")
NAMES = ROBOT.joint_names


def gesture(path, jump=False):
    t = np.arange(30) / ROBOT.rate_hz
    pos = np.tile(ROBOT.rest, (len(t), 1))
    pos[:, NAMES.index("head_pan")] = 0.2 * np.sin(2 * np.pi * 0.5 * t)
    if jump:
        pos[15:, NAMES.index("r_sho_pitch")] += 1.5  # 45 rad/s in one frame: fails the velocity check
    return save_trajectory(Trajectory(NAMES, pos, ROBOT.rate_hz), path)


def stream(loopback, traj, *extra):
    """`embody stream` to a fresh emulator behind the loopback port (a port that is not `sim`, so the
    confirmation rules of a real port apply), on the simulated clock: (exit code, goals received)."""
    loopback.start("op3")
    rc = main(["stream", str(traj), "--robot", "op3", "--port", loopback.port, "--no-ramp", *extra])
    goals = [c for c in loopback.commands() if c.get("item") == "Goal_Position"]
    return rc, goals


def last_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error:") and "Traceback" not in "\n".join(err)
    return err[-1]


def test_unvalidated_and_failed_trajectories_are_refused_and_a_passed_one_streams(tmp_path, capsys, loopback):
    good = gesture(tmp_path / "good.npz")
    rc, goals = stream(loopback, good)
    assert rc == 2 and goals == []
    err = last_error(capsys)
    assert "not validated (no good.verdict.json)" in err and "embody validate" in err

    bad = gesture(tmp_path / "bad.npz", jump=True)
    assert main(["validate", str(bad), "--robot", "op3"]) == 1
    assert "verdict:" in capsys.readouterr().out
    rc, goals = stream(loopback, bad)
    assert rc == 2 and goals == []
    assert "FAILED validation for op3 (velocity" in last_error(capsys)

    assert main(["validate", str(good), "--robot", "op3"]) == 0
    capsys.readouterr()
    tel = tmp_path / "tel.jsonl"
    rc, goals = stream(loopback, good, "--telemetry", str(tel))
    assert rc == 0 and goals
    header = json.loads(tel.read_text().splitlines()[0])["header"]
    assert header["validation"]["verdict"] == "passed" and header["validation"]["unvalidated"] is False


def test_a_changed_file_or_other_settings_need_validation_again(tmp_path, capsys):
    path = gesture(tmp_path / "g.npz")
    traj = Trajectory(NAMES, np.tile(ROBOT.rest, (3, 1)), ROBOT.rate_hz)
    save_trajectory(traj, path)

    class Passed:  # a report as sim.validate makes it: only `passed` and the checks are read
        passed, checks = True, []

    verdict.write_verdict(path, verdict.from_report(ROBOT, traj, Passed()))
    same = verdict.settings(None, ROBOT.rate_hz)
    assert verdict.check_verdict(path, ROBOT, traj, same).passed
    with pytest.raises(verdict.VerdictError, match="not with gains 640,0,0 at 30 Hz"):
        verdict.check_verdict(path, ROBOT, traj, verdict.settings((640, 0, 0), ROBOT.rate_hz))
    with pytest.raises(verdict.VerdictError, match="not with the robot's gains at 60 Hz"):
        verdict.check_verdict(path, ROBOT, traj, verdict.settings(None, 60.0))
    moved = Trajectory(NAMES, traj.positions + 1e-9, traj.fps)
    with pytest.raises(verdict.VerdictError, match="changed since it was validated"):
        verdict.check_verdict(path, ROBOT, moved, same)
    poppy = load_robot("poppy_torso")
    with pytest.raises(verdict.VerdictError, match="validated for op3, not for this poppy_torso"):
        verdict.check_verdict(path, poppy, traj, same)
    # The trajectory file itself is never rewritten; the verdicts live beside it.
    assert verdict.verdict_path(path) == tmp_path / "g.verdict.json"
    (tmp_path / "g.verdict.json").write_text("{not json")
    rc = main(["stream", str(path), "--robot", "op3", "--port", "sim"])
    assert rc == 2 and "not a readable verdict file" in last_error(capsys)


def test_unvalidated_needs_confirmation_on_a_real_port_and_is_recorded(tmp_path, capsys, monkeypatch,
                                                                      loopback):
    path = gesture(tmp_path / "g.npz")
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # a script: nobody to answer
    rc = main(["stream", str(path), "--robot", "op3", "--port", str(tmp_path / "ttyUSB9"), "--unvalidated"])
    assert rc == 2 and "asks for confirmation" in last_error(capsys)
    tel = tmp_path / "tel.jsonl"
    rc, goals = stream(loopback, path, "--unvalidated", "--yes", "--telemetry", str(tel))
    assert rc == 0 and goals
    header = json.loads(tel.read_text().splitlines()[0])["header"]
    assert header["validation"]["unvalidated"] is True and header["validation"]["confirmed"] == "--yes"
    assert "not validated" in header["validation"]["reason"]


def test_an_exit_2_port_error_leaves_no_telemetry_file(tmp_path, capsys):
    path = gesture(tmp_path / "g.npz")
    tel = tmp_path / "tel.jsonl"
    rc = main(["stream", str(path), "--robot", "op3", "--port", str(tmp_path / "ttyUSB9"), "--unvalidated",
               "--yes", "--telemetry", str(tel)])
    assert rc == 2 and "cannot open serial port" in last_error(capsys)
    assert not tel.exists()


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_unvalidated_on_a_real_port_asks_and_a_no_moves_nothing(tmp_path, capsys, monkeypatch, loopback):
    path = gesture(tmp_path / "g.npz")
    monkeypatch.setattr(sys, "stdin", _Terminal("no\n"))
    rc, goals = stream(loopback, path, "--unvalidated")
    assert rc == 1 and goals == [] and "not confirmed: nothing was streamed" in last_error(capsys)
    monkeypatch.setattr(sys, "stdin", _Terminal("yes\n"))
    tel = tmp_path / "tel.jsonl"
    rc, goals = stream(loopback, path, "--unvalidated", "--telemetry", str(tel))
    assert rc == 0 and goals
    assert json.loads(tel.read_text().splitlines()[0])["header"]["validation"]["confirmed"] == "typed yes"


def test_a_gains_override_is_a_setting_the_verdict_must_match(tmp_path, capsys, loopback):
    good = gesture(tmp_path / "g.npz")
    assert main(["validate", str(good), "--robot", "op3", "--gains", "640,0,0"]) == 0
    capsys.readouterr()
    rc, goals = stream(loopback, good)
    assert rc == 2 and goals == []
    assert "validated with gains 640,0,0 at 30 Hz, not with the robot's gains at 30 Hz" in last_error(capsys)
    rc, goals = stream(loopback, good, "--gains", "640,0,0")
    assert rc == 0 and goals
