"""Issue 15's rough edges on the robot side: each bad input gives one `error:` line and its exit code,
before the slow part; the telemetry says what a run was and how the servos were."""

from __future__ import annotations

import json

import numpy as np
import pytest

from embody.cli import main
from embody.errors import EmbodyError
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory

ROBOT = load_robot("op3")


def last_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error:") and "Traceback" not in "\n".join(err)
    return err[-1]


def test_perform_checks_the_port_before_generating(tmp_path, capsys, monkeypatch):
    import embody.perform

    def never(*_a, **_k):
        raise AssertionError("motion was generated before the port was checked")

    monkeypatch.setattr(embody.perform, "generate_motion", never)
    rc = main(["perform", str(tmp_path / "s.wav"), "--transcript", str(tmp_path / "t.tsv"), "--robot", "op3",
               "--checkpoint", "demo", "--port", str(tmp_path / "ttyUSB9")])
    assert rc == 2 and "ttyUSB9: cannot open serial port" in last_error(capsys)


def test_perform_at_the_wrong_baud_says_so_before_generating(tmp_path, capsys, monkeypatch):
    runner = pytest.importorskip("sim.servos.runner")
    import embody.perform

    monkeypatch.setattr(embody.perform, "generate_motion", lambda *a, **k: pytest.fail("generated"))
    with runner.start_process(servos="1..20:XM430-W350", baud=57600, strict_baud=True) as proc:
        rc = main(["perform", str(tmp_path / "s.wav"), "--transcript", str(tmp_path / "t.tsv"), "--robot",
                   "op3", "--checkpoint", "demo", "--port", proc.port])
    assert rc == 2 and "no servo answers at 2000000 baud" in last_error(capsys)


def test_the_motion_line_says_which_seconds(tmp_path, monkeypatch):
    import embody.perform as perform
    import retarget

    class Motion:
        n_frames, fps = 278, 30.0

    class Stop(EmbodyError):
        pass

    def stop(*_a, **_k):
        raise Stop("stop here")

    monkeypatch.setattr(perform, "generate_motion", lambda *a, **k: Motion())
    monkeypatch.setattr(retarget, "retarget_motion", stop)
    said = []
    for name in ("s.wav", "t.tsv"):
        (tmp_path / name).write_bytes(b"")
    opts = perform.PerformOptions(robot="op3", checkpoint="demo", port=None, progress=said.append)
    with pytest.raises(Stop):
        perform.perform(tmp_path / "s.wav", tmp_path / "t.tsv", opts)
    line = next(s for s in said if s.startswith("motion:"))
    assert line.startswith("motion: 278 frames at 30 fps (9.3 s of motion, generated in ")


def test_telemetry_records_the_settings_and_the_servo_status(tmp_path, loopback):
    pytest.importorskip("sim.servos.runner")
    rest = Trajectory(ROBOT.joint_names, np.tile(ROBOT.rest, (75, 1)), 30.0)
    path = save_trajectory(rest, tmp_path / "t.npz")
    tel = tmp_path / "tel.jsonl"
    loopback.start("op3", faults="hwerror:7=overheating@3.5")  # on the loop's simulated clock
    rc = main(["stream", str(path), "--robot", "op3", "--port", loopback.port, "--unvalidated", "--yes",
               "--telemetry", str(tel), "--speed", "0.5", "--torque-off", "--no-ramp"])
    assert rc == 1  # the hardware error aborts
    lines = [json.loads(x) for x in tel.read_text().splitlines()]
    header = lines[0]["header"]
    assert header["torque_off"] is True and header["speed"] == 0.5 and header["baud"] == 2_000_000
    ticks = [x for x in lines if "tick" in x]
    status = [t["status"] for t in ticks if "status" in t]
    assert status, "no tick carried the servo status"
    first = status[0]
    assert len(first["temperature_c"]) == len(ROBOT.joints)
    assert first["voltage_v"][0] == pytest.approx(12, abs=1)
    assert first["current_a"][0] is not None
    errors = [s["errors"] for s in status if s["errors"]]
    assert errors and "overheating" in errors[0][str(ROBOT.index("r_hip_yaw"))]
    assert len(status) < len(ticks) / 10  # a lower rate than the ticks (plus the error)
