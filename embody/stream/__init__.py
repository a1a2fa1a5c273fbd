"""The streaming runtime: a scheduling loop, the last-stage safety gate, monitoring, telemetry, sinks.

``Streamer`` (streamer.py) drives any ``Sink`` (sinks.py: the Dynamixel bus; an avatar later) at the
robot's rate; ``SafetyGate`` (gate.py) is the only way to the sink; ``Monitor`` (monitor.py) turns
thresholds into abort reasons; ``Telemetry`` (telemetry.py) writes the JSONL of docs/formats.md.
"""

from embody.stream.gate import SafetyGate
from embody.stream.monitor import Monitor, Thresholds
from embody.stream.sinks import DynamixelSink, Reading, Sink
from embody.stream.streamer import Streamer, StreamError, StreamOptions, plan_frames, ramp
from embody.stream.telemetry import Summary, Telemetry

__all__ = [
    "DynamixelSink",
    "Monitor",
    "Reading",
    "SafetyGate",
    "Sink",
    "StreamError",
    "StreamOptions",
    "Streamer",
    "Summary",
    "Telemetry",
    "Thresholds",
    "plan_frames",
    "ramp",
]
