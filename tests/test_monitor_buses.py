"""Monitor messages on a robot with several buses name the bus beside the servo id (ids repeat across
buses: the two-bus OP3's legs restart at 1), and the streamer built for a robot hands the monitor its
joints' buses; a one-bus robot's messages stay as they were."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from robot_yaml import two_bus_op3_raw, write_robot

from embody.robot import load_robot
from embody.robot_settings import Thresholds
from embody.stream import Streamer, StreamOptions
from embody.stream.monitor import Monitor
from embody.stream.sinks import Reading


def _silent(monitor: Monitor, i: int, n: int) -> str | None:
    """Feed reads where joint ``i`` never answers until the monitor aborts; its reason."""
    reason = None
    for _ in range(monitor.th.max_missed_replies):
        reason = monitor.check(Reading(position=np.zeros(n), missing=[i]))
    return reason


def test_a_two_bus_message_names_the_bus_and_a_one_bus_message_does_not():
    names, ids = ("r_sho_pitch", "r_hip_yaw"), (1, 1)
    two = Monitor(names, ids, Thresholds(), buses=("upper", "legs"))
    assert _silent(two, 1, 2) == ("no valid reply from servo 1 on bus legs (r_hip_yaw) for 5 consecutive "
                                  "reads (stopped answering)")
    hw = two.check(Reading(position=np.zeros(2), hw_errors={0: "overload"}))
    assert hw == "hardware error on servo 1 on bus upper (r_sho_pitch): overload"
    for one in (Monitor(names, (1, 2), Thresholds()), Monitor(names, (1, 2), Thresholds(), buses=("", ""))):
        assert "servo 2 (r_hip_yaw) for 5" in _silent(one, 1, 2)


def test_the_streamer_for_a_two_bus_robot_gives_the_monitor_each_joints_bus(tmp_path):
    spec = load_robot(write_robot(tmp_path, two_bus_op3_raw()))
    n = len(spec.joints)
    sink = SimpleNamespace(names=tuple(spec.joint_names), lower=spec.lower, upper=spec.upper)
    streamer = Streamer.for_robot(sink, spec, StreamOptions(rate_hz=spec.rate_hz), telemetry=None)
    legs = [i for i, j in enumerate(spec.joints) if j.bus == "legs"]
    i = legs[0]
    assert spec.joints[i].servo_id == 1
    reason = streamer.monitor.check(Reading(position=np.zeros(n), hw_errors={i: "overheating"}))
    assert reason == f"hardware error on servo 1 on bus legs ({spec.joint_names[i]}): overheating"
