"""Live ``perform`` latency and generation real-time factor against a local ``embody serve`` on the CPU.

The server runs as its own process (as the GPU host would be), on loopback; the robot side (client,
online retargeting, per-chunk validation, streamer) runs here against the emulator (``--port sim``).

Measured (medians):
- generation real-time factor: in-process ``GestureGenerator`` (baseline), ``POST /v1/gestures`` and
  the WebSocket stream (time to first chunk, and to the last);
- first-command latency: from the first audio byte sent to the first servo command written, live
  (chunk by chunk) vs offline (whole motion, retarget, validate, then stream) in the same process.

Checkpoint: the bundled demo checkpoint when present, else the tests' tiny TWH checkpoint trained for a
few steps (the report says which).
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import embody  # noqa: F401  - sets MUJOCO_GL before mujoco is imported
from bench._report import machine, write_section

REPO = Path(__file__).resolve().parents[1]
RUNS = int(os.environ.get("BENCH_RUNS", "3"))


def checkpoint(tmp: Path) -> tuple[str, list[str], str]:
    """(--checkpoint value, extra serve args, label)."""
    from embody.demo.assets import DEMO_CHECKPOINT

    if DEMO_CHECKPOINT.is_file():
        return "demo", [], "the bundled demo checkpoint (`--checkpoint demo`)"
    sys.path.insert(0, str(REPO / "tests"))
    from serve_toy import calm_checkpoint, tiny_twh_checkpoint

    paths = tiny_twh_checkpoint(tmp)
    calm = calm_checkpoint(paths["checkpoint"], tmp / "calm.pt")
    extra = ["--audio-model", str(paths["audio_model"]), "--text-model", str(paths["text_model"])]
    return str(calm), extra, ("the tests' tiny TWH checkpoint (configs/model/tiny.yaml, a few steps; "
                              "no demo checkpoint here)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(ckpt: str, extra: list[str], port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "embody", "serve", "--checkpoint", ckpt, "--port", str(port), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"embody serve exited: {proc.stderr.read()[-2000:]}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/v1/info", timeout=2) as r:
                json.loads(r.read())
                return proc
        except OSError:
            time.sleep(0.5)
    proc.kill()
    raise SystemExit("embody serve did not come up within 300 s")


def relaxed_robot(tmp: Path) -> Path:
    """op3 with every replay check reported but not failing (only for the latency figure when the
    model's motion does not validate; the report says so)."""
    import re

    text = (REPO / "configs" / "robots" / "op3.yaml").read_text()
    robots = REPO / "configs" / "robots"
    text = re.sub(r"(?m)^mjcf:\s*(\S+)", lambda m: f"mjcf: {(robots / m.group(1)).resolve()}", text)
    soft = ("[saturation, limits_achieved, self_collision, tracking_max, tracking_rms, tilt, foot_slide, "
            "feet_contact]")
    text = re.sub(r"(?m)^(\s*)soft_checks:.*$", lambda m: f"{m.group(1)}soft_checks: {soft}", text)
    p = tmp / "op3_relaxed.yaml"
    p.write_text(text)
    return p


def main() -> int:
    from embody.demo.assets import DEMO_SPEECH, DEMO_TRANSCRIPT
    from embody.perform import PerformOptions, ValidationRejected, checkpoint_sources, perform
    from embody.serve.client import GestureClient

    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    tmp = Path(tempfile.mkdtemp(prefix="bench-perform-"))
    ckpt, extra, label = checkpoint(tmp)
    import soundfile as sf

    speech_s = sf.info(str(DEMO_SPEECH)).duration
    wav, tsv = DEMO_SPEECH, DEMO_TRANSCRIPT

    # baseline: the generator in this process, no HTTP
    from embody.gesture.generate import GestureGenerator

    path, am, tm = checkpoint_sources(ckpt, *(extra[1::2] if extra else (None, None)))
    gen = GestureGenerator(path, "cpu", am, tm)
    # in one worker thread, as the server runs its jobs (on this shared 2-core machine a main-thread
    # run with torch's 2 intra-op threads was up to 10x slower than the same run in a worker thread)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)

    def generate_here():
        return pool.submit(gen.generate_motion, wav, tsv).result()

    generate_here()  # warm-up (feature models)

    port = free_port()
    server = start_server(ckpt, extra, port)
    url = f"http://127.0.0.1:{port}"
    try:
        info = GestureClient(url).info()
        client = GestureClient(url)
        client.generate(wav, tsv)  # warm-up
        # interleaved, so a change in the machine's load hits all three alike
        direct, http, first_chunk, whole_stream = [], [], [], []
        for _ in range(RUNS):
            t = time.perf_counter()
            generate_here()
            direct.append(time.perf_counter() - t)
            t = time.perf_counter()
            client.generate(wav, tsv)
            http.append(time.perf_counter() - t)
            t = time.perf_counter()
            st = client.stream(wav, tsv)
            st.header(timeout=300)
            it = iter(st)
            next(it)
            first_chunk.append(time.perf_counter() - t)
            for _ in it:
                pass
            whole_stream.append(time.perf_counter() - t)
        pool.shutdown()

        robot, note = "op3", ""
        try:  # does the model's motion validate on op3? (generate + retarget + validate, no streaming)
            perform(wav, tsv, PerformOptions(robot=robot, server=url, port=None, play_audio=False))
        except ValidationRejected as exc:
            robot = str(relaxed_robot(tmp))
            note = ("The model's motion failed validation on op3 (" + str(exc).splitlines()[0] + "), so "
                    "the perform runs use op3 with the replay checks reported but not failing "
                    "(commanded limits, velocity, acceleration and stability still enforced).")
        live = []
        for _ in range(RUNS):
            res = perform(wav, tsv, PerformOptions(robot=robot, server=url, live=True, port="sim",
                                                   play_audio=False))
            live.append(res.latency)

        offline = []
        for _ in range(max(1, RUNS - 1)):
            marks = {}
            tel = tmp / "offline.jsonl"

            def progress(text: str, marks=marks) -> None:
                if text.startswith("generating"):
                    marks["request"] = time.monotonic()

            perform(wav, tsv, PerformOptions(robot=robot, server=url, port="sim", play_audio=False,
                                             telemetry=tel, progress=progress))
            first = next(json.loads(x) for x in tel.read_text().splitlines() if '"tick"' in x)
            offline.append(first["t_sent"] - marks["request"])
    finally:
        server.terminate()
        server.wait(timeout=30)

    med = statistics.median
    lat = {k: med([r[k] for r in live]) for k in ("header_s", "first_chunk_s", "first_frames_s",
                                                  "first_command_s", "frame0_s")}
    held = med([r["held_ticks"] for r in live])
    ms = lambda v: f"{v * 1000:.0f} ms"  # noqa: E731
    rows = [
        ("generation in this process, worker thread (baseline), whole motion",
         f"{med(direct):.2f} s = RTF {speech_s / med(direct):.2f}"),
        ("`POST /v1/gestures` (server process), whole motion",
         f"{med(http):.2f} s = **RTF {speech_s / med(http):.2f}** "
         f"({med(http) / med(direct):.2f}x the baseline's time)"),
        ("`/v1/stream` WebSocket: first chunk", f"{med(first_chunk):.2f} s"),
        ("`/v1/stream` WebSocket: last chunk",
         f"{med(whole_stream):.2f} s = RTF {speech_s / med(whole_stream):.2f}"),
        ("live perform: first servo command after the first audio byte sent",
         f"**{ms(lat['first_command_s'])}** (header {ms(lat['header_s'])}, first chunk "
         f"{ms(lat['first_chunk_s'])}, retargeted + validated {ms(lat['first_frames_s'])})"),
        ("live perform: speech and motion frame 0 (after the soft start)",
         f"{ms(lat['frame0_s'])}; {held:.0f} ticks held waiting for chunks"),
        ("offline perform: first servo command (generate all, retarget, validate, stream)",
         f"{ms(med(offline))} = {med(offline) / lat['first_command_s']:.1f}x the live latency"),
    ]  # fmt: skip
    table = "| measurement | figure |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)
    body = f"""## Live perform latency and generation real-time factor (`bench/bench_perform.py`)

Machine: {machine()}; CPU only; load average at start {load}.
Command: `.venv/bin/python -m bench.bench_perform` (median of {RUNS} runs; offline of {max(1, RUNS - 1)}).

Checkpoint: {label}: model `{info["model"]}`, sampler {info["sampler"]}, {info["diffusion_steps"]} diffusion
steps; server `embody serve` in its own process on loopback, stream chunks of {info["stream"]["chunk_frames"]}
frames continuing {info["stream"]["overlap"]}. Speech: the bundled demo clip, {speech_s:.2f} s. Robot side in
this process: online retargeting to OP3, per-chunk MuJoCo validation, streamer to the emulator
(`--port sim`, its own process).

{table}

Real-time factor = seconds of speech per second of compute (> 1 is faster than real time). The
first-command latency is bounded below by the first chunk's generation; with RTF < 1 the robot waits
between chunks (held ticks) while staying on the speech's clock. Target (issue 9): measured and printed;
no figure set for the CPU. {note}
"""
    write_section("perform", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
