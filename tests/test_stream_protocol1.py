"""Poppy Torso: Protocol 1.0, MX-28 + AX-12A (bulk read impossible: one read per servo), seam limits."""

from __future__ import annotations

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.stream import DynamixelSink
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("sim.servos.runner")


def test_poppy_torso_streams_on_protocol_1(tmp_path, loopback):
    robot = load_robot("poppy_torso")
    sink = DynamixelSink(robot, "unused")  # limits narrowed where offsets push them past the seam
    assert (sink.lower >= robot.lower).all() and (sink.upper <= robot.upper).all()
    t = np.arange(45) / 30
    rest = np.clip(robot.rest, sink.lower, sink.upper)
    pos = np.tile(rest, (len(t), 1))
    k = robot.joint_names.index("head_z")
    pos[:, k] = 0.3 * np.sin(2 * np.pi * t)
    traj = save_trajectory(Trajectory(robot.joint_names, pos, 30.0), tmp_path / "p.npz")
    loopback.start("poppy_torso")  # the emulator in this process, on the loop's simulated clock
    rc = main(["stream", str(traj), "--robot", "poppy_torso", "--port", loopback.port, "--latency-ms", "1",
               "--unvalidated", "--yes"])
    assert rc == 0
    goals = [c for c in loopback.commands() if c.get("item") == "Goal_Position"]
    head = [c["value"] for c in goals if c["id"] == robot.joint("head_z").servo_id]
    assert len(head) >= 45 and max(head) - min(head) > 100  # the AX-12A head really moved
    for c in goals:  # every goal within the servo's narrowed limits, seen from the bus
        codec = next(x for x in sink.codecs if x.servo_id == c["id"])
        lo, hi = sorted((codec.unclipped_ticks(codec.lower), codec.unclipped_ticks(codec.upper)))
        assert lo <= c["value"] <= hi, (codec.name, c["value"], lo, hi)
