"""Streaming to the emulator coupled to MuJoCo: the servos end where the trajectory ends.

The emulator runs in this process on the loop's simulated clock (the ``loopback`` fixture, conftest.py):
the physics advances exactly as far as the stream's time, whatever else the machine is doing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.servo.units import decode
from embody.stream import DynamixelSink
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("sim.servos.physics")


def test_present_positions_end_within_2_degrees_of_the_final_pose(tmp_path, loopback):
    robot = load_robot("op3")
    names = robot.joint_names
    rate = robot.rate_hz
    t = np.arange(int(2.5 * rate)) / rate
    pos = np.tile(robot.rest, (len(t), 1))
    # Arms (held a little away from the body, so they do not touch it) and head gesture; legs stand.
    offset = {"r_sho_roll": 0.35, "l_sho_roll": -0.35, "r_el": 0.5, "l_el": -0.5}
    waves = {
        "r_sho_pitch": (0.4, 0.6),
        "l_sho_pitch": (-0.4, 0.6),
        "r_el": (0.3, 0.4),
        "l_el": (-0.3, 0.4),
        "head_pan": (0.4, 0.5),
        "head_tilt": (-0.2, 0.7),
    }
    for name in set(offset) | set(waves):
        k = names.index(name)
        amp, f = waves.get(name, (0.0, 0.0))
        pos[:, k] = robot.rest[k] + offset.get(name, 0.0) + amp * np.sin(2 * np.pi * f * t)
    assert (pos >= robot.lower).all() and (pos <= robot.upper).all()
    pos[-15:] = pos[-15]  # hold the final pose for half a second, as a gesture's end would
    traj = tmp_path / "t.npz"
    save_trajectory(Trajectory(names, pos, rate), traj)
    loopback.start("op3", physics=True)
    rc = main(["stream", str(traj), "--robot", "op3", "--port", loopback.port, "--latency-ms", "1",
               "--no-ramp", "--unvalidated", "--yes"])
    assert rc == 0
    # Ask the emulator (through the protocol, as any program on the port would) where servos are.
    sink = DynamixelSink(robot, loopback.port, latency_ms=1.0)
    sink.bus.open()
    state = sink.bus.read_state_retry()
    sink.bus.close()
    present = decode(sink.codecs, state.position)
    for j, q, p in zip(robot.joints, pos[-1], present, strict=True):
        assert abs(math.degrees(p - q)) <= 2.0, (
            f"{j.name}: present {math.degrees(p):.2f} vs {math.degrees(q):.2f} deg"
        )
