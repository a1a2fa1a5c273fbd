"""A robot and its on-screen twin on one loop: the Dynamixel emulator and VMC avatars together.

The avatar sinks ride the streamer's own loop (``StreamOptions.frame_sinks``): each trajectory tick
puts the robot's goal on the bus first and only then sends the avatar frame, and a receiver that is
not there costs the robot nothing.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path

from embody.avatar.receiver import VMCRecorder
from embody.avatar.streaming import avatar_sink
from embody.errors import SafeAbort
from embody.robot import load_robot
from embody.stream import DynamixelSink, Streamer, StreamOptions, Telemetry
from embody.stream.schedule import now
from embody.stream.simport import start_simulator

pytest.importorskip("sim.servos.runner")

N = 45


class _Timed:
    """Records when each avatar frame was handed over, around a real VMCSink."""

    def __init__(self, sink):
        self.sink, self.calls = sink, []

    def open(self):
        self.sink.open()

    def send(self, frame_index, t, goal=None):
        self.calls.append((frame_index, t, now()))
        return self.sink.send(frame_index, t, goal)

    def close(self):
        self.sink.close()


def test_robot_and_avatars_share_the_loop_and_the_robot_goes_first(tmp_path, free_udp_port):
    robot = load_robot("op3")
    rate = robot.rate_hz
    motion = shared_path("genea2023", "welcome.bvh")
    t = np.arange(N) / rate
    frames = np.tile(robot.rest, (N, 1))
    frames[:, robot.joint_names.index("head_pan")] = 0.3 * np.sin(2 * np.pi * 0.5 * t)
    tel_path = tmp_path / "tel.jsonl"
    with VMCRecorder() as rec, start_simulator("op3") as sim:
        live = _Timed(avatar_sink(motion, f"127.0.0.1:{rec.port}", rate, audio=motion.with_suffix(".wav")))
        gone = _Timed(avatar_sink(motion, f"127.0.0.1:{free_udp_port()}", rate))
        options = StreamOptions(rate_hz=rate, frame_sinks=(live, gone), soft_start=False, end_ramp=False)
        header = {"names": list(robot.joint_names), "rate_hz": rate, "robot": robot.name, "port": sim.port}
        streamer = Streamer(
            DynamixelSink(robot, sim.port),
            robot.joint_names,
            [j.servo_id for j in robot.joints],
            robot.lower,
            robot.upper,
            robot.max_velocity,
            robot.rest,
            options,
            Telemetry(tel_path, header),
        )
        try:
            summary = streamer.run(frames)
        except SafeAbort as exc:  # name the robot-side reason (e.g. a loaded machine's missed replies)
            pytest.fail(f"the robot stream aborted: {exc}; avatar calls: {len(live.calls)}")
        assert rec.wait_for(len(live.calls))
    ticks = [json.loads(x) for x in tel_path.read_text().splitlines() if '"tick"' in x]
    assert not summary.aborted and summary.ticks == len(ticks) >= N - summary.missed_deadlines
    # One avatar frame per trajectory tick, for both receivers, each sent after that tick's bus write.
    assert [c[0] for c in live.calls] == [x["tick"] for x in ticks] == [c[0] for c in gone.calls]
    for (_, t_frame, t_avatar), tick in zip(live.calls, ticks, strict=True):
        assert t_avatar >= tick["t_sent"]
        assert abs(t_frame - tick["tick"] / rate) < 1e-9
    # The live receiver got every frame with its mouth value; the missing one was refused, not waited on.
    assert len(rec.frames) == len(ticks) and all("A" in f.blends for f in rec.frames)
    assert gone.sink.stats.refused > 0 and gone.sink.stats.sent + gone.sink.stats.refused == len(ticks)
