"""Faults injected by the emulator: behaviour, exit code, telemetry, and the bus side.

Each test runs the real CLI (``embody stream``) and dynamixel-sdk against ``sim.servos``, then checks
from the emulator's record that no Goal_Position outside the joint limits and no step above
max_velocity * dt ever reached a servo. The emulator runs in this process behind a loopback port, on
a simulated clock the streaming loop shares (the ``loopback`` fixture, tests/conftest.py): the
same bytes and fault times as on a pty, seconds of motion in a fraction of a second. One real-time smoke
test (SIGINT to ``python -m embody stream`` with the emulator in its own process, on a pty) keeps the
whole path honest.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.servo.units import JointCodec
from embody.stream.simport import start_simulator
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("sim.servos.runner")

ROBOT = load_robot("op3")
RATE = ROBOT.rate_hz
NAMES = ROBOT.joint_names


def write_traj(path, seconds=4.0, jump=False, nan=False, beyond=False):
    t = np.arange(int(seconds * RATE)) / RATE
    pos = np.tile(ROBOT.rest, (len(t), 1))
    pos[:, 0] = 0.6 * np.sin(2 * np.pi * 0.5 * t)  # r_sho_pitch
    pos[:, NAMES.index("head_pan")] = 0.4 * np.sin(2 * np.pi * 0.3 * t)
    if jump:
        pos[len(t) // 2 :, 0] += 1.5
    if beyond:
        pos[:, NAMES.index("head_pan")] = 3.0  # far outside +-90 deg
    traj = Trajectory(NAMES, pos, RATE)
    if nan:
        pos[10, 2] = math.nan
        with open(path, "wb") as fh:
            np.savez(fh, names=np.array(NAMES), positions=pos, fps=np.float64(RATE))
    else:
        save_trajectory(traj, path)
    return path


def read_telemetry(path):
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert "header" in lines[0] and "summary" in lines[-1]
    return lines[0]["header"], [x for x in lines if "tick" in x], lines[-1]["summary"]


def assert_bus_side_safe(commands):
    """From the emulator's record: every goal within limits, every step within max_velocity * dt."""
    goals = {}
    for c in commands:
        if c.get("item") == "Goal_Position":
            goals.setdefault(c["id"], []).append(c["value"])
    assert goals, "no goal reached the bus"
    for j in ROBOT.joints:
        from embody.servo.tables import table_for

        codec = JointCodec(
            j.name, j.servo_id, table_for(j.model, 2.0), j.direction, j.zero_offset, j.lower, j.upper
        )
        lo, hi = sorted((codec.unclipped_ticks(j.lower), codec.unclipped_ticks(j.upper)))
        ticks = np.array(goals.get(j.servo_id, []))
        assert ticks.size, f"servo {j.servo_id} got no goals"
        assert ticks.min() >= lo and ticks.max() <= hi, f"{j.name}: goal outside [{lo}, {hi}]"
        max_step = j.max_velocity / RATE / codec.table.rad_per_tick + 1
        steps = np.abs(np.diff(ticks))
        assert steps.max(initial=0) <= max_step, f"{j.name}: step {steps.max()} > {max_step:.1f} ticks"


def stream(tmp_path, loopback, traj, faults=None, extra=()):
    """``embody stream`` to the in-process emulator on the simulated clock: (exit code, telemetry, record)."""
    tel = tmp_path / "tel.jsonl"
    loopback.start("op3", faults=faults)
    rc = main(["stream", str(traj), "--robot", "op3", "--port", loopback.port, "--latency-ms", "1",
               "--telemetry", str(tel), "--unvalidated", "--yes", *extra])
    return rc, tel, loopback.commands()


def test_clean_stream_completes_and_telemetry_matches_design(tmp_path, capsys, loopback):
    rc, tel, cmds = stream(tmp_path, loopback, write_traj(tmp_path / "t.npz", seconds=2.0))
    assert rc == 0
    header, ticks, summary = read_telemetry(tel)
    assert {k: header[k] for k in ("names", "rate_hz", "robot", "torque_off", "speed", "gains")} == {
        "names": NAMES, "rate_hz": RATE, "robot": "op3", "torque_off": False, "speed": 1.0,
        "gains": {n: "factory" for n in NAMES}}  # the OP3's YAML sets no gains
    assert header["baud"] == ROBOT.bus.baudrate and header["validation"]["unvalidated"] is True
    assert set(ticks[0]) == {"tick", "t_sched", "t_sent", "late_ms", "goal", "present"}
    assert set(summary) == {"ticks", "missed_deadlines", "jitter_ms", "clamps", "aborted", "reason"}
    assert summary["aborted"] is False and summary["reason"] is None
    # Every frame was played or, on a busy host, skipped (counted): none is lost silently.
    assert summary["ticks"] == len(ticks) and len(ticks) + summary["missed_deadlines"] >= 2 * RATE
    assert "stream completed" in capsys.readouterr().out
    # Deadlines are absolute: within a phase (soft start, trajectory, ramp to rest) tick k is due at
    # t0 + k / RATE, so a skipped tick leaves a gap in the tick numbers and never shifts the clock.
    offsets = np.array([t["t_sched"] - t["tick"] / RATE for t in ticks])
    new_phase = np.abs(np.diff(offsets)) > 1e-5
    assert new_phase.sum() <= 2
    assert all(np.ptp(p) <= 2e-6 for p in np.split(offsets, np.flatnonzero(new_phase) + 1))
    # The clip moves at most half the velocity limit per tick: the gate changes nothing unless a tick
    # was skipped, and then only the catch-up steps (two moving joints, at most one per tick skipped).
    numbers = [t["tick"] for t in ticks]
    skipped = sum(b - a - 1 for a, b in zip(numbers, numbers[1:], strict=False))
    assert summary["clamps"] <= 2 * 2 * skipped
    assert_bus_side_safe(cmds)


def test_servo_stops_answering_mid_stream_aborts_safely(tmp_path, capsys, loopback):
    rc, tel, cmds = stream(tmp_path, loopback, write_traj(tmp_path / "t.npz"), faults="silent:5@2.0")
    assert rc == 1
    _, ticks, summary = read_telemetry(tel)
    assert (
        summary["aborted"]
        and "servo 5 (r_el)" in summary["reason"]
        and "stopped answering" in summary["reason"]
    )
    assert any(t["present"] is None for t in ticks)
    err = capsys.readouterr().err
    assert "error: no valid reply from servo 5 (r_el)" in err and "Traceback" not in err
    # The others were ramped to rest after the abort: the last goals are the rest pose.
    last = np.array(ticks[-1]["goal"])
    ok = [i for i, n in enumerate(NAMES) if n != "r_el"]
    assert np.allclose(last[ok], ROBOT.rest[ok], atol=1e-6)
    assert_bus_side_safe(cmds)


def test_brief_silence_and_corrupt_replies_degrade_and_continue(tmp_path, loopback):
    rc, tel, cmds = stream(
        tmp_path, loopback, write_traj(tmp_path / "t.npz"), faults="silent:3@1.8-1.9,crc:all@2.4-2.5"
    )
    assert rc == 0
    _, ticks, summary = read_telemetry(tel)
    assert not summary["aborted"]
    assert sum(t["present"] is None for t in ticks) >= 2  # the lost reads show as present: null
    assert_bus_side_safe(cmds)


def test_hardware_error_aborts_with_the_servo_and_bits(tmp_path, loopback):
    traj = write_traj(tmp_path / "t.npz")
    rc, tel, cmds = stream(tmp_path, loopback, traj, faults="hwerror:5=overload@2.0")
    assert rc == 1
    _, ticks, summary = read_telemetry(tel)
    assert len(ticks) > 10  # the fault came mid-stream
    assert summary["aborted"] and "hardware error on servo 5 (r_el)" in summary["reason"]
    assert "overload" in summary["reason"]
    assert_bus_side_safe(cmds)


def test_port_vanishing_aborts_without_a_traceback(tmp_path, capsys, loopback):
    rc, tel, cmds = stream(tmp_path, loopback, write_traj(tmp_path / "t.npz"), faults="vanish@2.0")
    assert rc == 1
    _, ticks, summary = read_telemetry(tel)
    assert len(ticks) > 10  # the port went mid-stream
    assert summary["aborted"] and "serial port lost" in summary["reason"]
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert_bus_side_safe(cmds)


def test_jump_and_out_of_limit_targets_are_clamped_on_the_bus(tmp_path, loopback):
    traj = write_traj(tmp_path / "t.npz", seconds=2.0, jump=True, beyond=True)
    rc, tel, cmds = stream(tmp_path, loopback, traj, extra=("--ramp-speed", "1"))
    assert rc == 0
    _, _, summary = read_telemetry(tel)
    assert summary["clamps"] > 0 and not summary["aborted"]
    assert_bus_side_safe(cmds)


def test_nan_trajectory_is_refused_before_the_bus(tmp_path, capsys, loopback):
    rc, tel, cmds = stream(tmp_path, loopback, write_traj(tmp_path / "t.npz", nan=True))
    assert rc == 2
    err = capsys.readouterr().err
    assert "non-finite value nan at frame 10, joint 'r_sho_roll'" in err
    assert not tel.exists()
    assert not [c for c in cmds if c.get("item") == "Goal_Position"]


@pytest.mark.slow
@pytest.mark.realtime
def test_sigint_during_the_stream_ramps_to_rest_and_exits_1(tmp_path):
    """The real-time smoke test: the CLI in its own process, the emulator in another, on a pty."""
    traj = write_traj(tmp_path / "t.npz", seconds=6.0)
    rec, tel = tmp_path / "record.jsonl", tmp_path / "tel.jsonl"
    sim = start_simulator("op3", record=rec)
    try:
        cmd = ["stream", str(traj), "--robot", "op3", "--port", sim.port, "--telemetry", str(tel),
               "--unvalidated", "--yes"]
        proc = subprocess.Popen([sys.executable, "-m", "embody", *cmd], stderr=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not tel.exists() or tel.stat().st_size < 20000):
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        sim.close()
    assert proc.returncode == 1, err
    assert "error: SIGINT received" in err and "Traceback" not in err
    _, ticks, summary = read_telemetry(tel)
    assert summary["aborted"] and summary["reason"] == "SIGINT received"
    assert np.allclose(ticks[-1]["goal"], ROBOT.rest, atol=1e-6)
    assert_bus_side_safe(sim.commands())


def test_torque_off_dry_run_and_gains_reach_the_servos(tmp_path, loopback):
    rc, tel, cmds = stream(
        tmp_path,
        loopback,
        write_traj(tmp_path / "t.npz", seconds=1.0),
        extra=("--torque-off", "--gains", "640,10,5", "--no-ramp"),
    )
    assert rc == 0
    torque = [c["value"] for c in cmds if c.get("item") == "Torque_Enable" and c["id"] == 1]
    assert torque and torque[-1] == 0 and 1 not in torque  # torque was never enabled
    gains = {
        c["item"]: c["value"] for c in cmds if c["id"] == 1 and str(c.get("item")).startswith("Position_")
    }
    assert gains == {"Position_P_Gain": 640, "Position_I_Gain": 10, "Position_D_Gain": 5}
    assert_bus_side_safe(cmds)
