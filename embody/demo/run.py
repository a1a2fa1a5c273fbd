"""``embody demo``: the whole product on this computer, with nothing else: no robot, no GPU, no network.

The bundled speech (espeak-ng, synthesised by the project) and its word timings -> the bundled demo
checkpoint -> gesture motion (BVH) -> retargeted to the OP3 -> validated in MuJoCo -> streamed at
30 Hz to the emulated Dynamixel bus with MuJoCo physics behind the servos -> an mp4 of the robot
beside the source skeleton, with the speech. It composes the same library pieces as ``embody perform
--checkpoint demo --port sim --physics --render`` (GestureGenerator, retarget_motion, sim.validate,
sim.render, the Streamer on the emulator), including "never stream a trajectory that failed
validation" (exit 1), and plays the motion as the OP3 file's ``retarget.profiles.generated`` says
(``PROFILE``): at 0.75 of its size, low-passed at 4 Hz, retargeted inside safety margins (why: the
comments there and docs/retarget.md).

Outputs in OUT (default ``demo/``):

- ``speech.wav``, ``speech.tsv``: the input (cropped with ``--seconds``)
- ``motion.bvh``: the generated motion on the TWH-layout skeleton
- ``trajectory.npz``: the OP3 joint trajectory (``names``, ``positions`` rad, ``fps``)
- ``validation.json``: the MuJoCo validation report
- ``demo.mp4``: the validation replay at 1280x720, robot beside the source skeleton (the OP3's meshes
  where Menagerie is installed, else its collision primitives), a strip with the speech waveform, a
  playhead and the current word, the verdict and the stream's telemetry as a caption; speech muxed
- ``report.html``: the validation and retarget reports as one self-contained page of plots
- ``telemetry.jsonl``: the streamer's per-tick record (goal, present position read back, lateness)
- ``summary.json``: what the terminal summary says, machine-readable

The demo model is trained on a synthetic corpus with random-feature speech encoders: it shows the
machinery, not human-likeness (said in the terminal output too).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from embody.demo.assets import DEMO_LABEL, DEMO_SPEECH, DEMO_TRANSCRIPT
from embody.errors import UsageError

OUTPUTS = {
    "speech": "speech.wav",
    "transcript": "speech.tsv",
    "motion": "motion.bvh",
    "trajectory": "trajectory.npz",
    "validation": "validation.json",
    "video": "demo.mp4",
    "report": "report.html",
    "telemetry": "telemetry.jsonl",
    "summary": "summary.json",
}


@dataclass
class DemoResult:
    out: Path
    files: dict[str, Path]
    passed: bool
    stream: dict[str, Any] | None = None
    tracking: dict[str, Any] | None = None
    timings: dict[str, float] = field(default_factory=dict)
    amplitude: float = 1.0
    playback: dict[str, Any] = field(default_factory=dict)  # retarget_motion's report["playback"]


def prepare_speech(out: Path, seconds: float | None = None) -> tuple[Path, Path]:
    """Copy the bundled speech into OUT; with ``seconds``, only its first seconds (words that end by then)."""
    import soundfile as sf

    wav, tsv = out / OUTPUTS["speech"], out / OUTPUTS["transcript"]
    if seconds is None:
        shutil.copyfile(DEMO_SPEECH, wav)
        shutil.copyfile(DEMO_TRANSCRIPT, tsv)
        return wav, tsv
    if not (math.isfinite(seconds) and seconds >= 1.0):
        raise UsageError(f"--seconds must be at least 1, got {seconds}")
    audio, rate = sf.read(str(DEMO_SPEECH), dtype="float32")
    sf.write(str(wav), audio[: int(round(seconds * rate))], rate, "PCM_16")
    lines = []
    for line in DEMO_TRANSCRIPT.read_text().splitlines():
        fields = line.split("\t")
        if len(fields) >= 3 and float(fields[1]) <= seconds:
            lines.append(line)
    tsv.write_text("".join(line + "\n" for line in lines))
    return wav, tsv


def tracking_error(telemetry: Path, window: int = 4) -> dict[str, Any] | None:
    """Final and worst tracking error from the telemetry: each joint's present position (read back from
    the emulated servos, moved by MuJoCo physics) against the nearest of the last ``window`` goals, as
    the streamer's monitor measures it."""
    header, ticks = None, []
    with open(telemetry) as fh:
        for line in fh:
            rec = json.loads(line)
            if "header" in rec:
                header = rec["header"]
            elif "tick" in rec:
                ticks.append(rec)
    if header is None or not ticks:
        return None
    names = header["names"]
    errs = []
    for i, rec in enumerate(ticks):
        if rec.get("present") is None:
            continue
        present = np.asarray(rec["present"], dtype=float)
        goals = np.asarray([t["goal"] for t in ticks[max(0, i - window + 1) : i + 1]], dtype=float)
        errs.append(np.abs(goals - present).min(axis=0))
    if not errs:
        return None
    e = np.degrees(np.asarray(errs))
    final = e[-1]
    worst = int(np.argmax(final))
    return {
        "final_max_deg": round(float(final.max()), 3),
        "final_max_joint": names[worst],
        "final_mean_deg": round(float(final.mean()), 3),
        "stream_p95_deg": round(float(np.percentile(e, 95)), 3),
        "stream_max_deg": round(float(e.max()), 3),
    }


#: The robot file's profile for model-generated motion (amplitude, smoothing, joint and collision margins),
#: the same one ``embody perform`` plays; validation still uses the real, un-narrowed robot.
PROFILE = "generated"


def run_demo(
    out: str | Path = "demo",
    seconds: float | None = None,
    say: Callable[[str], None] = print,
    seed: int = 0,
    amplitude: float | None = None,
    look: str = "auto",
    overlay: bool = False,
    port: str | None = None,
) -> DemoResult:
    """The demo chain into ``out``; raises ``ValidationRejected`` (exit 1) without streaming on a failed
    validation, after writing the motion, trajectory, report and report page. ``amplitude`` overrides the
    profile's; ``look`` and ``overlay`` are the video's (``sim.render``). ``port``: stream to this
    Dynamixel port instead of starting the emulator with physics in its own process (``embody demo``
    never passes one; the tests pass the in-process loopback on a simulated clock)."""
    from embody.demo.assets import DEMO_CHECKPOINT
    from embody.gesture.features import read_word_timings
    from embody.gesture.generate import GestureGenerator
    from embody.motion import write_bvh
    from embody.perform import ValidationRejected
    from embody.report import write_page
    from embody.robot import load_robot
    from embody.trajectory import save_trajectory
    from retarget import playback_settings, retarget_motion
    from sim import render
    from sim.validate import format_table, validate

    if amplitude is not None and not (0 < amplitude <= 1):
        raise UsageError(f"--amplitude must be in (0, 1], got {amplitude}")
    if look not in render.LOOKS:
        raise UsageError(f"--look must be one of {', '.join(render.LOOKS)}, got {look!r}")
    spec = load_robot("op3")
    playback_settings(spec, PROFILE, amplitude)  # a bad profile fails here, before any generation
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUTS.values():  # never leave a previous run's file looking like this run's
        (out / name).unlink(missing_ok=True)
    files = {k: out / v for k, v in OUTPUTS.items()}
    t0 = time.perf_counter()

    def step(text: str) -> None:
        say(f"[{time.perf_counter() - t0:5.1f} s] {text}")

    say(f"embody demo -> {out}/")
    say(f"note: {DEMO_LABEL}")
    speech, transcript = prepare_speech(out, seconds)
    _threads()
    step("generating motion with the demo checkpoint (CPU) ...")
    gen = GestureGenerator(DEMO_CHECKPOINT, "cpu")
    motion = gen.generate_motion(speech, transcript, seed=seed)
    write_bvh(motion, files["motion"])
    step(f"motion: {motion.n_frames} frames at {motion.fps:g} fps -> {files['motion']}")
    traj, rt_report = retarget_motion(motion, spec, profile=PROFILE, amplitude=amplitude)
    playback = rt_report["playback"]
    save_trajectory(traj, files["trajectory"])
    step(f"retargeted to {spec.name} at {playback['amplitude']:g} amplitude: {traj.n_frames} frames -> "
         f"{files['trajectory']}; validating in MuJoCo ...")  # fmt: skip
    report = validate(spec, traj, source=files["trajectory"].name)
    files["validation"].write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    table = format_table(report)
    say(table)
    step("drawing the report page ...")
    write_page(files["report"], report, retarget=rt_report, motion=motion, trajectory=traj, spec=spec,
               title="embody demo: validation and retargeting", look=look)
    step(f"report page -> {files['report']}")
    if not report.passed:
        say(f"validation FAILED: nothing was streamed; report in {files['validation']}, plots in "
            f"{files['report']}")
        raise ValidationRejected(
            f"the trajectory failed validation in MuJoCo; nothing was streamed (see {files['report']})",
            report.to_dict(),
        )
    summary = _stream(spec, traj, files["telemetry"], step, port)
    result = DemoResult(out, files, passed=True, amplitude=playback["amplitude"], playback=playback)
    result.stream = summary.as_dict()
    result.tracking = tracking_error(files["telemetry"])
    step("rendering the robot beside the source skeleton, with the speech and the stream's figures ...")
    avatar = render.load_avatar(files["motion"], report.fps, report.n_frames)
    words = [(w.start, w.end, w.text) for w in read_word_timings(transcript)]
    render.render_video(report.replay, files["video"], audio=speech, avatar=avatar, words=words,
                        caption=caption(report, result), look=look, overlay=overlay)
    step(f"video -> {files['video']}")
    result.timings["total_s"] = round(time.perf_counter() - t0, 1)
    _write_summary(result, motion)
    for line in summary_lines(result, motion):
        say(line)
    return result


def caption(report, result: DemoResult) -> list[str]:
    """The video's two caption lines: the verdict, then what the stream to the emulated servos measured."""
    lines = [f"validation {'PASSED' if report.passed else 'FAILED'} in MuJoCo: {report.robot}, "
             f"{report.n_frames} frames at {report.fps:g} fps, {len(report.checks)} checks  |  "
             "demo model (synthetic corpus): the machinery, not human-likeness"]
    s, t = result.stream, result.tracking
    if s is not None:
        line = (f"stream to emulated Dynamixel servos with physics: {s['ticks']} ticks at 30 Hz, "
                f"{s['missed_deadlines']} missed deadlines, jitter p99 {s['jitter_ms']['p99']:.1f} ms, "
                f"clamps {s['clamps']}")
        if t is not None:
            line += f"  |  tracking p95 {t['stream_p95_deg']:.2f} deg, max {t['stream_max_deg']:.2f} deg"
        lines.append(line)
    return lines


def _stream(spec, traj, telemetry: Path, step: Callable[[str], None], port: str | None = None):
    """30 Hz to the emulated bus (its own process, servos moved by MuJoCo physics), as `embody stream
    --port sim --physics` does, or to ``port``; the ramp from the present pose to the first frame and
    back is the streamer's."""
    from embody.stream.simport import start_simulator

    if port is not None:
        return _stream_to(spec, traj, telemetry, step, port)
    step("starting the emulated Dynamixel bus with MuJoCo physics ...")
    with start_simulator(str(spec.path), physics=True) as sim:
        return _stream_to(spec, traj, telemetry, step, sim.port)


def _stream_to(spec, traj, telemetry: Path, step: Callable[[str], None], port: str):
    from embody.stream import DynamixelSink, Streamer, StreamOptions, Telemetry, Thresholds, plan_frames

    sink = DynamixelSink(spec, port, None)
    rate = float(spec.rate_hz)
    options = StreamOptions(rate_hz=rate, thresholds=Thresholds.from_mapping(spec.monitoring))
    header = {"names": list(spec.joint_names), "rate_hz": rate, "robot": spec.name, "port": port}
    streamer = Streamer.for_robot(sink, spec, options, Telemetry(telemetry, header))
    frames = plan_frames(traj, spec.joint_names, spec.rest, rate)
    step(f"streaming {len(frames)} frames to {port} at {rate:g} Hz ...")
    summary = streamer.run(frames)
    step(summary.human(rate))
    return summary


def _threads() -> None:
    """One torch thread: the demo model is small, and on a busy 2-core machine two threads were 3-4x
    slower than one (measured while training it)."""
    import torch

    torch.set_num_threads(1)


def _write_summary(result: DemoResult, motion) -> None:
    data = {
        "model": DEMO_LABEL,
        "files": {k: str(p) for k, p in result.files.items()},
        "motion_frames": motion.n_frames,
        "fps": motion.fps,
        "amplitude": result.amplitude,
        "smoothing_hz": result.playback.get("smoothing_hz"),
        "retarget_margins": {"joint_limit_deg": result.playback.get("joint_margin_deg"),
                             "collision_m": result.playback.get("collision_margin_m")},
        "retarget_profile": result.playback.get("profile"),
        "validation_passed": result.passed,
        "stream": result.stream,
        "tracking_error": result.tracking,
        "timings": result.timings,
    }
    result.files["summary"].write_text(json.dumps(data, indent=2) + "\n")


def summary_lines(result: DemoResult, motion) -> list[str]:
    lines = ["", "embody demo: summary"]
    for key, path in result.files.items():
        size = path.stat().st_size if path.is_file() else 0
        lines.append(f"  {key:<11} {path}  ({size / 1024:.0f} KiB)")
    lines.append(
        f"  motion      {motion.n_frames} frames at {motion.fps:g} fps "
        f"({motion.n_frames / motion.fps:.1f} s) on the TWH-layout skeleton -> OP3"
    )
    lines.append("  validation  PASSED in MuJoCo (report: validation.json)")
    s = result.stream
    if s is not None:
        j = s["jitter_ms"]
        lines.append(
            f"  stream      {'ABORTED: ' + str(s['reason']) if s['aborted'] else 'completed'}: {s['ticks']} "
            f"ticks, missed deadlines {s['missed_deadlines']}, jitter p50 {j['p50']:.2f} ms "
            f"p99 {j['p99']:.2f} ms max {j['max']:.2f} ms, clamps {s['clamps']}"
        )
    t = result.tracking
    if t is not None:
        lines.append(
            f"  tracking    final {t['final_max_deg']:.2f} deg max ({t['final_max_joint']}), "
            f"{t['final_mean_deg']:.2f} deg mean; during the stream p95 {t['stream_p95_deg']:.2f} deg, "
            f"max {t['stream_max_deg']:.2f} deg (emulated servos with MuJoCo physics)"
        )
    lines.append(f"  time        {result.timings['total_s']:.1f} s")
    lines.append(f"  note        {DEMO_LABEL}")
    lines.append("")
    lines.append(f"  the video:       {result.files['video'].resolve()}")
    lines.append(f"  the report page: {result.files['report'].resolve()}")
    lines += open_hints([result.files["report"], result.files["video"]])
    return lines


def open_hints(paths: list[Path]) -> list[str]:
    """How to open the page and the video here, when this machine has a browser (or a desktop opener)."""
    for opener in ("xdg-open", "open", "chromium", "firefox", "google-chrome"):
        if shutil.which(opener):
            return [f"  to open:         {opener} {p.resolve()}" for p in paths]
    return []
