"""The whole chain as one function: speech -> motion -> robot trajectory -> MuJoCo verdict -> servos.

``perform(speech, transcript, options)``:

- offline (default): the whole motion (a local checkpoint, or ``POST /v1/gestures`` of a server) ->
  ``retarget_motion`` -> ``sim.validate``; a trajectory that fails validation is never streamed
  (``ValidationRejected``, exit 1, the report's table in the message); then optional render, then the
  streamer with the speech started on the same clock as frame 0 (and optional VMC avatar).
- live (``options.live``): the server's WebSocket stream; each chunk is retargeted online
  (``OnlineRetargeter``, the offline stages run causally) and validated with the frames before it as
  context, then queued (``embody.stream.live.Feed``) for the same ``Streamer``, playing them through
  ``LiveFrames`` as soon as the first validated frames exist.
  A chunk that fails validation, or a stream that breaks, stops the robot with a ramp to rest
  (never a held stale pose); the latency from the first audio byte sent to the first servo command
  is measured and reported.

Both paths retarget with the same playback settings (amplitude, smoothing, joint and collision margins):
the robot file's ``retarget.profiles.generated`` where it has one, else its ``retarget:`` section as
written; ``options.profile`` / ``options.amplitude`` override (``--profile``, ``--amplitude``).
Validation always checks the real, un-narrowed robot.

No torch here unless a local checkpoint is used (``embody.gesture`` is imported only then).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from embody.errors import CheckFailed, EmbodyError, SafeAbort, UsageError

log = logging.getLogger(__name__)

class ValidationRejected(CheckFailed):
    """The trajectory failed validation in MuJoCo, so nothing was streamed (exit 1)."""

    def __init__(self, message: str, report: dict | None = None):
        super().__init__(message)
        self.report = report


def checkpoint_sources(name_or_path, audio_model=None, text_model=None) -> tuple[Path, object, object]:
    """(checkpoint path, audio model, text model): for ``demo``, the bundled checkpoint and its bundled
    speech encoders unless given, so the name works from any working directory."""
    from embody.demo import assets as demo_assets

    path = demo_assets.resolve_checkpoint(name_or_path)
    if demo_assets.is_demo(name_or_path):
        audio_model = audio_model or str(demo_assets.DEMO_AUDIO_MODEL)
        text_model = text_model or str(demo_assets.DEMO_TEXT_MODEL)
    return path, audio_model, text_model


@dataclass
class PerformOptions:
    robot: str = "op3"
    checkpoint: str | Path | None = None
    server: str | None = None
    token: str | None = None
    port: str = "sim"  # serial device, "sim" (the emulator in its own process) or None (no streaming)
    ports: dict[str, str] | None = None  # a robot with buses: bus name -> device (port unused unless "sim")
    baud: int | None = None
    physics: bool = False  # with port "sim"
    live: bool = False
    render: str | Path | None = None
    html: str | Path | None = None  # the validation + retarget report page (embody.report)
    avatar: str | None = None  # HOST:PORT of a VMC receiver
    play_audio: bool = True  # through sounddevice when installed
    motion_out: str | Path | None = None
    trajectory_out: str | Path | None = None
    report_out: str | Path | None = None
    telemetry: str | Path | None = None
    sample: dict[str, Any] = field(default_factory=dict)  # seed, guidance_scale, sampler, steps
    device: str | None = None
    audio_model: str | None = None
    text_model: str | None = None
    interlocutor_audio: str | Path | None = None
    interlocutor_transcript: str | Path | None = None
    stall_timeout_s: float = 10.0  # live: no new frames for this long -> stop safely
    ramp_speed: float = 0.25
    progress: Callable[[str], None] | None = None
    sim_record: str | Path | None = None  # with port "sim": the emulator's command record (tests)
    profile: str | None = None  # retarget profile; None: the robot's 'generated' if any; 'none': the section
    amplitude: float | None = None  # overrides the profile's amplitude (0, 1]


@dataclass
class PerformResult:
    motion: Any = None
    trajectory: Any = None
    validation: dict | None = None
    retarget_report: dict | None = None
    summary: Any = None  # embody.stream.Summary
    latency: dict | None = None
    video: Path | None = None
    frames_streamed: int = 0
    playback: dict | None = None  # the retarget playback settings used (retarget_motion's "playback")


def _say(opts: PerformOptions, text: str) -> None:
    if opts.progress is not None:
        opts.progress(text)


def _write_json(path: str | Path | None, data: dict) -> None:
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data, indent=2) + "\n")


def _check_inputs(speech: Path, transcript: Path, opts: PerformOptions) -> None:
    for label, p in (("speech", speech), ("--transcript", transcript)):
        if not Path(p).is_file():
            raise UsageError(f"{p}: {label} file not found")
    if (opts.checkpoint is None) == (opts.server is None):
        raise UsageError("perform needs exactly one of --checkpoint C or --server URL")
    if opts.live and opts.server is None:
        raise UsageError("--live streams from a server's WebSocket: give --server URL")
    if opts.live and opts.render:
        raise UsageError("--render needs the whole trajectory first; it cannot be combined with --live")
    if opts.live and opts.html:
        raise UsageError("--html needs the whole trajectory first; it cannot be combined with --live")
    if opts.live and opts.avatar:
        raise UsageError("--avatar needs the whole motion first; it cannot be combined with --live")
    if opts.live and opts.port is None:
        raise UsageError("--live needs a --port to stream to")
    if opts.physics and opts.port != "sim":
        raise UsageError("--physics only applies with --port sim")
    if opts.amplitude is not None and not 0 < opts.amplitude <= 1:
        raise UsageError(f"--amplitude must be in (0, 1], got {opts.amplitude}")
    from embody.gesture.features import check_transcript_file  # the transcript check generate and serve use

    check_transcript_file(transcript, speech, "--transcript")


def playback(spec, opts: PerformOptions) -> tuple[str | None, dict]:
    """(profile, settings) both paths retarget with; checked here so a bad robot file or ``--profile``
    fails (exit 2) before any motion is generated."""
    from retarget import generated_profile, playback_settings

    profile = generated_profile(spec) if opts.profile is None else opts.profile
    return profile, playback_settings(spec, profile, opts.amplitude)


# ------------------------------------------------------------------------------------- generation
def generate_motion(speech: Path, transcript: Path, opts: PerformOptions):
    if opts.server is not None:
        from embody.serve.client import GestureClient

        client = GestureClient(opts.server, token=opts.token)
        return client.generate(speech, transcript, interlocutor_audio=opts.interlocutor_audio,
                               interlocutor_transcript=opts.interlocutor_transcript, **opts.sample)
    from embody.gesture.generate import GestureGenerator

    ckpt, audio_model, text_model = checkpoint_sources(opts.checkpoint, opts.audio_model, opts.text_model)
    gen = GestureGenerator(ckpt, opts.device, audio_model, text_model)
    return gen.generate_motion(speech, transcript, opts.interlocutor_audio, opts.interlocutor_transcript,
                               **{k: v for k, v in opts.sample.items() if v is not None})  # fmt: skip


# --------------------------------------------------------------------------------------- streaming
def _audio_hook(speech: Path, opts: PerformOptions) -> Callable[[], None] | None:
    """Speech playback started by the streamer at frame 0's instant (sounddevice, when present)."""
    if not opts.play_audio:
        return None
    try:
        import sounddevice  # type: ignore[import-not-found]
    except ImportError:
        _say(opts, "note: speech not played (install sounddevice for audio output); timing unchanged")
        return None
    import soundfile

    data, rate = soundfile.read(str(speech), dtype="float32")

    def play() -> None:
        try:
            sounddevice.play(data, rate)
        except Exception as exc:  # noqa: BLE001 - no output device must not stop the robot
            log.warning("speech playback failed: %s", exc)

    return play


class _Rig:
    """The robot's sink, streamer options and (with port 'sim') the emulator process. ``playback`` (the
    retarget settings the trajectory was made with) is recorded in the telemetry header."""

    def __init__(self, spec, opts: PerformOptions, playback: dict | None = None):
        from embody.stream import Thresholds
        from embody.stream.simport import start_simulator, start_simulators
        from embody.stream.sinks import sink_for

        self.spec = spec
        self.playback = playback
        self.sim = None
        ports = opts.ports
        if opts.port == "sim" and spec.buses:  # one emulator process per bus, as one adapter per bus
            if opts.physics:
                raise UsageError("--physics simulates the whole robot in one emulator: not available for a "
                                 "robot on several buses")
            self.sim = start_simulators(str(spec.path), [b for b in spec.buses
                                                         if any(j.bus == b for j in spec.joints)],
                                        baudrate=opts.baud)  # fmt: skip
            ports = self.sim.ports
        elif opts.port == "sim":
            self.sim = start_simulator(str(spec.path), baudrate=opts.baud, physics=opts.physics,
                                       record=opts.sim_record)  # fmt: skip
        try:
            self.port = ports if spec.buses else self.sim.port if self.sim else opts.port
            self.sink = sink_for(spec, None if spec.buses else self.port, ports, baudrate=opts.baud)
        except BaseException:
            self.close()
            raise
        self.rate = float(spec.rate_hz)
        self.thresholds = Thresholds.from_mapping(spec.monitoring)

    def header(self) -> dict:
        head = {"names": list(self.spec.joint_names), "rate_hz": self.rate, "robot": self.spec.name,
                "port": self.port}  # fmt: skip
        if self.playback is not None:
            head["retarget_playback"] = self.playback
        return head

    def streamer(self, telemetry_path, **options):
        """The one ``Streamer`` for this robot at its rate and thresholds; ``options``: StreamOptions."""
        from embody.stream import Streamer, StreamOptions, Telemetry

        opts = StreamOptions(rate_hz=self.rate, thresholds=self.thresholds, **options)
        return Streamer.for_robot(self.sink, self.spec, opts, Telemetry(telemetry_path, self.header()))

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()


# ----------------------------------------------------------------------------------------- offline
def perform(speech: str | Path, transcript: str | Path, opts: PerformOptions) -> PerformResult:
    """Run the chain; see the module docstring. Raises ``ValidationRejected`` / ``SafeAbort`` (exit 1)."""
    speech, transcript = Path(speech), Path(transcript)
    _check_inputs(speech, transcript, opts)
    if opts.live:
        return perform_live(speech, transcript, opts)
    from embody.robot import load_robot
    from retarget import describe_playback, retarget_motion
    from sim.validate import format_table, validate

    spec = load_robot(opts.robot)
    profile, settings = playback(spec, opts)
    res = PerformResult()
    t = time.perf_counter()
    _say(opts, f"generating motion ({'server ' + opts.server if opts.server else 'checkpoint'}) ...")
    res.motion = generate_motion(speech, transcript, opts)
    _say(opts, f"motion: {res.motion.n_frames} frames at {res.motion.fps:g} fps "
               f"({res.motion.n_frames / res.motion.fps:.1f} s of motion, generated in "
               f"{time.perf_counter() - t:.1f} s)")  # fmt: skip
    if opts.motion_out:
        from embody.motion import save_motion

        Path(opts.motion_out).parent.mkdir(parents=True, exist_ok=True)
        save_motion(res.motion, opts.motion_out)
    res.trajectory, res.retarget_report = retarget_motion(res.motion, spec, source=speech.name,
                                                          profile=profile, amplitude=opts.amplitude)
    res.playback = res.retarget_report["playback"]
    if opts.trajectory_out:
        from embody.trajectory import save_trajectory

        Path(opts.trajectory_out).parent.mkdir(parents=True, exist_ok=True)
        save_trajectory(res.trajectory, opts.trajectory_out)
    _say(opts, f"retargeted to {spec.name} ({describe_playback(res.playback)}): {res.trajectory.n_frames} "
               "frames; validating in MuJoCo ...")  # fmt: skip
    report = validate(spec, res.trajectory, source=speech.name)
    res.validation = report.to_dict()
    _write_json(opts.report_out, res.validation)
    if opts.trajectory_out:
        _write_verdict(opts.trajectory_out, spec, res.trajectory, report)
    table = format_table(report)
    if opts.html:  # passing or failing: a failed verdict is what the page is most useful for
        from embody.report import write_page

        page = write_page(opts.html, report, retarget=res.retarget_report, motion=res.motion,
                          trajectory=res.trajectory, spec=spec, title=f"embody perform {speech.name}")
        _say(opts, f"page: {page}")
    if not report.passed:
        raise ValidationRejected(
            "the trajectory failed validation in MuJoCo; nothing was streamed\n" + table, res.validation
        )
    _say(opts, table)
    if opts.render:
        res.video = _render(report, res.motion, speech, opts, transcript)
        _say(opts, f"video: {res.video}")
    if opts.port is None:
        return res
    res.summary = _stream_offline(spec, res, speech, opts)
    return res


def _write_verdict(path, spec, traj, report) -> None:
    """Leave the verdict beside ``--trajectory-out`` as `embody validate` does, so the saved file streams
    without validating again; only if the file reads back as exactly what was validated."""
    from embody import verdict
    from embody.trajectory import load_trajectory

    if verdict.trajectory_digest(load_trajectory(path)) != verdict.trajectory_digest(traj):
        log.warning("%s does not read back as the validated trajectory: no verdict written", path)
        return
    verdict.write_verdict(path, verdict.from_report(spec, traj, report))


def _render(report, motion, speech: Path, opts: PerformOptions, transcript: Path | None = None) -> Path:
    import tempfile

    from embody.gesture.features import read_word_timings
    from embody.motion import write_bvh
    from sim import render
    from sim.validate import verdict_line

    with tempfile.TemporaryDirectory() as tmp:
        bvh = Path(tmp) / "motion.bvh"
        write_bvh(motion, bvh)
        avatar = render.load_avatar(bvh, report.fps, report.n_frames)
    words = [(w.start, w.end, w.text) for w in read_word_timings(transcript)] if transcript else None
    return render.render_video(report.replay, opts.render, audio=speech, avatar=avatar, words=words,
                               caption=[f"validation {verdict_line(report)}"])


def _stream_offline(spec, res: PerformResult, speech: Path, opts: PerformOptions):
    from embody.stream import plan_frames

    rig = _Rig(spec, opts, res.playback)
    try:
        frame_sinks = ()
        if opts.avatar:
            from embody.avatar.streaming import avatar_sink

            frame_sinks = (avatar_sink(res.motion, opts.avatar, rig.rate, audio=speech),)
        streamer = rig.streamer(opts.telemetry, ramp_speed=opts.ramp_speed,
                                on_start=_audio_hook(speech, opts), frame_sinks=frame_sinks)
        frames = plan_frames(res.trajectory, spec.joint_names, spec.rest, rig.rate)
        _say(opts, f"streaming {len(frames)} frames to {rig.port} at {rig.rate:g} Hz ...")
        try:
            summary = streamer.run(frames)
        except SafeAbort:
            _say(opts, streamer.tel.summary.human(rig.rate))
            raise
        res.frames_streamed = len(frames)
        _say(opts, summary.human(rig.rate))
        return summary
    finally:
        rig.close()


# -------------------------------------------------------------------------------------------- live
def perform_live(speech: Path, transcript: Path, opts: PerformOptions) -> PerformResult:
    from embody.robot import load_robot
    from embody.serve.client import GestureClient
    from embody.stream.live import Feed, LiveFrames
    from embody.trajectory import Trajectory
    from retarget import describe_playback
    from retarget.online import OnlineRetargeter
    from retarget.smoothing import causal_lag_frames
    from sim.model import build
    from sim.validate import format_table, validate

    spec = load_robot(opts.robot)
    profile, settings = playback(spec, opts)
    client = GestureClient(opts.server, token=opts.token)
    res = PerformResult(playback=settings)
    feed = Feed()
    marks: dict[str, float] = {}
    failed: dict[str, Any] = {}
    context = 3  # frames before a chunk replayed with it: velocity/acceleration across the seam
    names = list(spec.joint_names)
    sim_model = build(spec)
    chunks: list[np.ndarray] = []

    def produce() -> None:
        stream = None
        try:
            marks["request"] = time.monotonic()
            stream = client.stream(speech, transcript, interlocutor_audio=opts.interlocutor_audio,
                                   interlocutor_transcript=opts.interlocutor_transcript, **opts.sample)
            header = stream.header(timeout=client.timeout_s)
            marks["header"] = time.monotonic()
            ahead = live_lookahead(header, float(spec.rate_hz))
            rt = OnlineRetargeter(spec, header.skeleton, source="stream", profile=profile,
                                  amplitude=opts.amplitude, lookahead=ahead)
            _say(opts, f"live: {rt.describe()}")
            done = 0

            def send(q: np.ndarray) -> None:
                nonlocal done
                if not len(q):
                    return
                prev = chunks[-1][-context:] if chunks else q[:0]
                block = np.concatenate([prev, q])
                rep = validate(spec, Trajectory(tuple(names), block, float(spec.rate_hz)),
                               source=f"stream frames {done}..{done + len(q) - 1}", sim=sim_model)
                if not rep.passed:
                    failed["report"] = rep.to_dict()
                    failed["table"] = format_table(rep)
                    raise ValidationRejected(f"frames {done}..{done + len(q) - 1} failed validation in "
                                             f"MuJoCo; they were not streamed", rep.to_dict())  # fmt: skip
                chunks.append(q)
                done += len(q)
                feed.push(q)
                marks.setdefault("first_frames", time.monotonic())

            for chunk in stream:
                marks.setdefault("first_chunk", time.monotonic())
                send(rt.push(chunk))
            send(rt.flush())  # the frames still waiting for their look-ahead
            feed.finish()
        except BaseException as exc:  # noqa: BLE001 - the streamer turns it into a safe stop
            feed.finish(exc)
        finally:
            if stream is not None:
                stream.close()

    worker = threading.Thread(target=produce, name="embody-live-feed", daemon=True)
    rig = _Rig(spec, opts, settings)
    try:
        streamer = rig.streamer(opts.telemetry, ramp_speed=opts.ramp_speed,
                                on_start=_audio_hook(speech, opts))
        source = LiveFrames(feed, stall_timeout_s=opts.stall_timeout_s, on_open=worker.start)
        lag = "" if not settings["smoothing_hz"] else (
            f", causal smoothing lag {causal_lag_frames(settings['smoothing_hz'], rig.rate):.1f} frames")
        _say(opts, f"live: retargeting each chunk ({describe_playback(settings)}{lag})")
        _say(opts, f"live: streaming from {opts.server} to {rig.port} at {rig.rate:g} Hz ...")
        try:
            res.summary = streamer.run(source)
        except SafeAbort as exc:
            _say(opts, streamer.tel.summary.human(rig.rate))
            res.latency = _latency(marks, streamer)
            if isinstance(feed.error, ValidationRejected):
                _write_json(opts.report_out, failed.get("report") or {})
                raise ValidationRejected(f"{feed.error}; the robot ramped to rest\n{failed.get('table', '')}",
                                         failed.get("report")) from None  # fmt: skip
            if isinstance(feed.error, EmbodyError) and not isinstance(feed.error, SafeAbort):
                if feed.count() == 0:  # refused before any motion: bad input, say so as such
                    raise feed.error from None
            raise SafeAbort(f"{exc}; the robot ramped to rest") from None
        res.latency = _latency(marks, streamer)
        res.frames_streamed = feed.count()
        traj = Trajectory(tuple(names), np.concatenate(chunks), float(spec.rate_hz)) if chunks else None
        res.trajectory = traj
        if traj is not None and opts.trajectory_out:
            from embody.trajectory import save_trajectory

            save_trajectory(traj, opts.trajectory_out)
        _say(opts, res.summary.human(rig.rate))
        _say(opts, format_latency(res.latency))
        return res
    finally:
        rig.close()
        worker.join(timeout=5)


def live_lookahead(header, rate: float) -> int:
    """Frames of look-ahead for the live retargeter: the server's chunk overlap (at the robot's rate).
    Why: the server has generated those frames of the next chunk's cross-fade when a chunk arrives, so
    waiting for them adds no more than the overlap's latency and lets the plan start a stroke early."""
    return max(int(round(header.overlap * rate / float(header.fps))), 0)


def format_latency(lat: dict) -> str:
    def ms(key: str) -> str:
        v = lat.get(key)
        return "-" if v is None else f"{v * 1000:.0f} ms"

    return (f"latency: first servo command {ms('first_command_s')} after the first audio frame was sent "
            f"(stream header {ms('header_s')}, first chunk {ms('first_chunk_s')}, validated "
            f"{ms('first_frames_s')}); speech and motion frame 0 at {ms('frame0_s')}; "
            f"{lat.get('held_ticks', 0)} ticks held waiting for motion")


def _latency(marks: dict[str, float], streamer) -> dict[str, float | None]:
    t0 = marks.get("request")

    def rel(t: float | None) -> float | None:
        return None if t is None or t0 is None else round(t - t0, 4)

    return {
        "header_s": rel(marks.get("header")),
        "first_chunk_s": rel(marks.get("first_chunk")),
        "first_frames_s": rel(marks.get("first_frames")),
        "first_command_s": rel(streamer.t_first_command),
        "frame0_s": rel(streamer.t_frame0),
        "held_ticks": streamer.held_ticks,
    }
