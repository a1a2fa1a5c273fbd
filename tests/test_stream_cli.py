"""`embody stream` bad inputs: one `error:` line, exit 2, nothing sent."""

from __future__ import annotations

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory

ROBOT = load_robot("op3")


@pytest.fixture
def traj(tmp_path):
    return str(
        save_trajectory(Trajectory(ROBOT.joint_names, np.tile(ROBOT.rest, (5, 1)), 30.0), tmp_path / "t.npz")
    )


def run_err(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error:") and "Traceback" not in "\n".join(err)
    return rc, err[-1]


def test_physics_needs_sim(capsys, traj):
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "/dev/ttyUSB9", "--physics"])
    assert rc == 2 and "--physics and --faults only apply with --port sim" in err


def test_bad_ramp_speed(capsys, traj):
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "sim", "--ramp-speed", "0"])
    assert rc == 2 and "--ramp-speed" in err


def test_missing_trajectory_and_unknown_robot(capsys, tmp_path, traj):
    rc, err = run_err(capsys, ["stream", str(tmp_path / "none.npz"), "--robot", "op3", "--port", "sim"])
    assert rc == 2 and "none.npz: no such file" in err
    rc, err = run_err(capsys, ["stream", traj, "--robot", "no_such_robot", "--port", "sim"])
    assert rc == 2


def test_trajectory_joint_the_robot_lacks(capsys, tmp_path):
    path = save_trajectory(Trajectory(("tail",), np.zeros((3, 1)), 30.0), tmp_path / "x.npz")
    rc, err = run_err(capsys, ["stream", str(path), "--robot", "op3", "--port", "sim"])
    assert rc == 2 and "['tail'] are not joints of the robot" in err


def test_port_that_does_not_exist(capsys, tmp_path, traj):
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", str(tmp_path / "ttyUSB9"),
                                "--unvalidated", "--yes"])
    assert rc == 2 and "cannot open serial port" in err


def test_unsupported_baud(capsys, traj):
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "sim", "--baud", "4500000",
                                "--unvalidated"])
    assert rc == 2 and "baud rate 4500000" in err


def test_audio_without_sounddevice(capsys, traj, tmp_path):
    pytest.importorskip("soundfile")
    try:
        import sounddevice  # noqa: F401

        pytest.skip("sounddevice is installed")
    except ImportError:
        pass
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "sim", "--audio", "x.wav"])
    assert rc == 2 and "sounddevice" in err


def test_wrong_servo_model_on_the_bus(capsys, traj):
    runner = pytest.importorskip("sim.servos.runner")
    with runner.start_process(servos="1..20:XL430-W250", baud=2_000_000) as proc:
        rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", proc.port,
                                    "--unvalidated", "--yes"])
    assert rc == 2 and "servo 1 is XL430-W250 (model 1060), configured XM430-W350 (1020)" in err


def test_bad_gains_and_speed(capsys, traj):
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "sim", "--gains", "1,2"])
    assert rc == 2 and "--gains expects three non-negative integers P,I,D, got '1,2'" in err
    rc, err = run_err(capsys, ["stream", traj, "--robot", "op3", "--port", "sim", "--speed", "2"])
    assert rc == 2 and "--speed must be in (0, 1]" in err
