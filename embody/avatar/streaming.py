"""Avatars on the streamer's loop: alone, or beside a robot, never on a loop of their own.

The streamer (``embody.stream``) owns the clock: absolute monotonic deadlines, the start time on the
shared clock, the audio start hook and the telemetry. Avatar sinks (``VMCSink``) ride on it as *frame
sinks* (``StreamOptions.frame_sinks``): opened before the robot's sink (a bad target fails before
anything moves), sent trajectory frame i and its time right after each tick's bus write (so the bus
write is never delayed by them and the bundle is built while the servos' reply is in flight),
closed at the end. ``NoRobot`` is the streamer ``Sink`` with no joints, for an avatar alone.

This module composes ``embody.stream`` and ``embody.avatar``; neither imports the other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from embody.avatar.errors import AvatarError
from embody.avatar.mouth import mouth_track
from embody.avatar.vmc import VMCSink, parse_target
from embody.avatar.vrm import retarget_vrm
from embody.motion import Motion, load_motion
from embody.stream import Streamer, StreamOptions, Summary, Telemetry
from embody.stream.schedule import now
from embody.stream.sinks import Reading


class NoRobot:
    """A ``Sink`` with no joints: the streamer's loop, clock and telemetry without a bus."""

    names: tuple[str, ...] = ()

    def open(self) -> Reading:
        return Reading(position=np.zeros(0))

    def send(self, goal: np.ndarray) -> float:
        return now()

    def read_present(self, reply_by: float | None = None) -> Reading | None:
        return None

    def close(self, torque_off: bool) -> None:
        return None


def stream_avatars(
    frame_sinks: Sequence,
    n_frames: int,
    rate_hz: float,
    *,
    telemetry: str | Path | None = None,
    start_at: float | None = None,
    on_start: Callable[[], None] | None = None,
    header: dict | None = None,
) -> Summary:
    """Play ``n_frames`` frames at ``rate_hz`` to ``frame_sinks`` on the streamer's loop, no robot.

    Every tick of the telemetry is one frame (no soft start or ramp: there is nothing to move safely).
    """
    options = StreamOptions(
        rate_hz=rate_hz,
        soft_start=False,
        end_ramp=False,
        start_at=start_at,
        on_start=on_start,
        frame_sinks=tuple(frame_sinks),
    )
    head = {"names": [], "rate_hz": rate_hz, "robot": None, "port": None}
    head.update(header or {})
    tel = Telemetry(telemetry, head)
    empty = np.zeros(0)
    streamer = Streamer(NoRobot(), (), (), empty, empty, empty, empty, options, tel)
    return streamer.run(np.zeros((int(n_frames), 0)))


def avatar_sink(
    motion: Motion | str | Path,
    target: str,
    rate_hz: float,
    *,
    audio: str | Path | None = None,
    skeleton: str | Path | None = None,
    bind_port: int | None = None,
) -> VMCSink:
    """A ready ``VMCSink`` for ``StreamOptions.frame_sinks``: ``motion`` (a Motion or a BVH/npz path)
    resampled to the stream's ``rate_hz``, so trajectory frame i is motion frame i; ``target`` is
    ``"HOST:PORT"``; ``audio`` drives the mouth. This is what ``perform --avatar HOST:PORT`` and
    ``stream --avatar`` use, beside the robot's ``DynamixelSink``."""
    if not isinstance(motion, Motion):
        motion = load_motion(motion)
    if motion.n_frames == 0:
        raise AvatarError("the motion for the avatar has no frames")
    if abs(motion.fps - rate_hz) > 1e-6 * rate_hz:
        motion = motion.resample(rate_hz)
    host, port = parse_target(target)
    mouth = None if audio is None else mouth_track(audio, rate_hz)
    return VMCSink(retarget_vrm(motion, skeleton), host, port, mouth=mouth, bind_port=bind_port)
