"""The embedded demo: the bundled checkpoint resolves by name, travels with its own speech encoders, and
``embody demo`` runs the whole chain into every promised file (a shortened run), refusing to stream a
trajectory that fails validation."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from embody.cli import main
from embody.demo import assets as demo_assets
from embody.demo.assets import DEMO_CHECKPOINT, resolve_checkpoint
from embody.demo.run import OUTPUTS
from embody.errors import EmbodyError

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------------------ resolver
def test_demo_name_resolves_to_the_bundled_checkpoint():
    assert resolve_checkpoint("demo") == DEMO_CHECKPOINT
    assert DEMO_CHECKPOINT.is_file()
    assert DEMO_CHECKPOINT.stat().st_size < 8e6  # "a few MB"


def test_other_names_are_paths(tmp_path):
    assert resolve_checkpoint(tmp_path / "x.pt") == tmp_path / "x.pt"
    assert resolve_checkpoint("./demo") == Path("demo")  # the way to name a file called demo


def test_missing_bundled_checkpoint_is_a_one_line_error(monkeypatch, tmp_path):
    monkeypatch.setattr(demo_assets, "DEMO_CHECKPOINT", tmp_path / "gone.pt")
    with pytest.raises(EmbodyError, match=r"gone\.pt: the bundled demo checkpoint is missing; rebuild"):
        resolve_checkpoint("demo")


def test_model_info_accepts_demo(capsys):
    assert main(["model-info", "demo", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == "demo" and info["kind"] == "gesture"


# -------------------------------------------------------------------------------- bundled encoders
def test_checkpoint_names_its_encoders_relative_to_the_package():
    import torch

    ckpt = torch.load(DEMO_CHECKPOINT, map_location="cpu", weights_only=False)
    feats = ckpt["features"]
    assert feats["audio_model"] == "embody/assets/demo_model/audio_encoder"
    assert feats["text_model"] == "embody/assets/demo_model/text_encoder"
    assert feats["dim"] == 64
    assert "train_state" not in ckpt  # inference only: no optimiser state in the repository


def test_encoders_load_from_any_working_directory(tmp_path, monkeypatch):
    from embody.gesture.features import AudioFeatures, TextFeatures, read_word_timings

    monkeypatch.chdir(tmp_path)
    audio = AudioFeatures("embody/assets/demo_model/audio_encoder")
    text = TextFeatures("embody/assets/demo_model/text_encoder")
    x = np.random.default_rng(0).standard_normal(16000).astype(np.float32)
    assert audio(x, 30).shape == (30, 64)
    words = read_word_timings(demo_assets.DEMO_TRANSCRIPT)
    ids = text.tokenizer(" ".join(w.text for w in words), add_special_tokens=False)["input_ids"]
    assert text.tokenizer.unk_token_id not in ids  # the demo transcript is inside the vocabulary
    assert np.abs(text(words, 100)).sum() > 0


def test_feature_models_are_rebuilt_bit_for_bit(tmp_path):
    from embody.demo.training import build_feature_models

    build_feature_models(tmp_path)
    for part in ("audio_encoder", "text_encoder"):
        new = (tmp_path / part / "model.safetensors").read_bytes()
        assert new == (demo_assets.DEMO_MODEL_DIR / part / "model.safetensors").read_bytes(), part
    assert (tmp_path / "text_encoder" / "tokenizer.json").read_text() == (
        demo_assets.DEMO_MODEL_DIR / "text_encoder" / "tokenizer.json"
    ).read_text()


# ------------------------------------------------------------------------------------- embody demo
@pytest.mark.slow
def test_demo_end_to_end_writes_every_file(tmp_path, loopback):
    """The whole chain in this process, streaming through dynamixel-sdk to the emulated servos with
    physics on the loopback's simulated clock (no real-time wait); `embody demo` itself, with its
    emulator process and real-time stream, is the subprocess test below."""
    from embody.demo.run import run_demo

    out, said = tmp_path / "out", []
    loopback.start("op3", physics=True)
    run_demo(out, seconds=1, say=said.append, port=loopback.port)  # the shortest: video ~3 s CPU a second
    text = "\n".join(said)
    for name in OUTPUTS.values():
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "not human-likeness" in text and "validation  PASSED" in text and "stream      completed" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["validation_passed"] and summary["motion_frames"] == 30
    assert summary["stream"]["ticks"] >= 30 and not summary["stream"]["aborted"]
    assert summary["tracking_error"]["final_max_deg"] < 20
    # the robot file's profile for generated motion, as the demo played it
    from embody.robot import load_robot
    from retarget import playback_settings

    played = playback_settings(load_robot("op3"), "generated", 0.75)
    assert summary["amplitude"] == played["amplitude"] == 0.75
    assert summary["smoothing_hz"] == played["smoothing_hz"] == 4.0
    assert summary["retarget_margins"] == {"joint_limit_deg": played["joint_margin_deg"],
                                           "collision_m": played["collision_margin_m"]} == {
        "joint_limit_deg": 6.0, "collision_m": 0.005}
    assert summary["retarget_profile"] == "generated"
    traj = np.load(out / "trajectory.npz")
    assert traj["positions"].shape[0] == 30 and len(traj["names"]) == traj["positions"].shape[1]
    assert json.loads((out / "validation.json").read_text())["passed"] is True
    lines = (out / "telemetry.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["header"]["port"] == "loopback" and "summary" in json.loads(lines[-1])
    assert summary["stream"]["missed_deadlines"] == 0  # the simulated clock: no tick is ever late
    goals = [c for c in loopback.commands() if c.get("item") == "Goal_Position"]
    assert len({c["id"] for c in goals}) == 20 and len(goals) >= 20 * 30  # every servo, every frame
    from media import probe

    video = probe(out / "demo.mp4")
    assert (video.video_codec, video.width, video.height, video.fps) == ("h264", 1280, 720, 30.0)
    assert video.audio_codec == "aac" and abs(video.duration_s - 1.0) < 0.1
    assert f"the video:       {(out / 'demo.mp4').resolve()}" in text
    assert f"the report page: {(out / 'report.html').resolve()}" in text
    page = (out / "report.html").read_text()
    assert "PASSED: op3" in page and "Retargeting:" in page and "l_hand" in page


@pytest.mark.slow
@pytest.mark.realtime  # a real-time stream to the emulator's own process: ahead of the parallel pass's CPU
def test_embody_demo_runs_as_users_run_it(tmp_path):
    """`embody demo` as a user starts it: its own interpreter, the emulator with physics in its own
    process on a pty, a 30 Hz stream in real time, every file written, exit 0."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "embody", "demo", "--out", str(out), "--seconds", "1"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "validation  PASSED" in proc.stdout and "stream      completed" in proc.stdout
    assert "Traceback" not in proc.stderr
    for name in OUTPUTS.values():
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    header = json.loads((out / "telemetry.jsonl").read_text().splitlines()[0])["header"]
    assert header["port"].startswith("/dev/pts/")  # the emulator's pty, not the loopback
    summary = json.loads((out / "summary.json").read_text())
    assert summary["motion_frames"] == 30 and not summary["stream"]["aborted"]
    assert summary["tracking_error"]["final_max_deg"] < 20


def test_failed_validation_is_never_streamed(tmp_path, monkeypatch, capsys):
    import retarget

    real = retarget.retarget_motion

    def wild(motion, spec, *a, **k):  # the arms thrown far past their limits
        traj, report = real(motion, spec, *a, **k)
        from embody.trajectory import Trajectory

        pos = traj.positions.copy()
        pos[:, :] = spec.upper + 0.5
        return Trajectory(traj.names, pos, traj.fps), report

    monkeypatch.setattr(retarget, "retarget_motion", wild)
    out = tmp_path / "out"
    assert main(["demo", "--out", str(out), "--seconds", "1.5"]) == 1
    captured = capsys.readouterr()
    assert "validation FAILED: nothing was streamed" in captured.out
    assert "error: the trajectory failed validation" in captured.err
    assert json.loads((out / "validation.json").read_text())["passed"] is False
    assert not (out / "telemetry.jsonl").exists() and not (out / "demo.mp4").exists()
    assert "FAILED: op3" in (out / "report.html").read_text()  # the page says where it failed


def test_demo_plays_the_robot_files_generated_profile(tmp_path, monkeypatch):
    """Margins, smoothing and amplitude come from op3.yaml's retarget.profiles.generated (here a copy with
    other numbers), not from the demo's code; validation still sees the real limits."""
    import yaml

    import retarget
    from embody.demo.run import run_demo
    from embody.perform import ValidationRejected
    from embody.robot import ROBOTS_DIR, load_robot

    raw = yaml.safe_load((ROBOTS_DIR / "op3.yaml").read_text())
    raw["mjcf"] = str((ROBOTS_DIR / raw["mjcf"]).resolve())
    raw["retarget"]["profiles"]["generated"] = {"amplitude": 0.6, "smoothing_hz": 3.0, "joint_margin_deg": 9,
                                                "collision": {"margin": 0.05}}
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "op3.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    monkeypatch.setenv("EMBODY_ROBOTS_DIR", str(robots))
    real, seen = retarget.retarget_motion, {}

    def capture(motion, spec, *a, **k):  # record what the demo retargeted, then fail validation (fast)
        traj, report = real(motion, spec, *a, **k)
        seen.update(report=report, positions=traj.positions, spec=spec)
        from embody.trajectory import Trajectory

        return Trajectory(traj.names, np.tile(spec.upper + 0.5, (traj.n_frames, 1)), traj.fps), report

    monkeypatch.setattr(retarget, "retarget_motion", capture)
    with pytest.raises(ValidationRejected):
        run_demo(tmp_path / "out", seconds=1.5, say=lambda _: None)
    assert seen["report"]["playback"] == {"profile": "generated", "amplitude": 0.6, "smoothing_hz": 3.0,
                                          "joint_margin_deg": 9.0, "collision_margin_m": 0.05}
    spec = seen["spec"]
    assert spec.path == (robots / "op3.yaml").resolve()
    assert np.array_equal(spec.lower, load_robot("op3").lower)  # the robot itself is not narrowed
    solved = [spec.index(j) for j in spec.retarget["joints"]]
    y = seen["positions"][:, solved]
    m = np.radians(9.0)
    assert (y >= spec.lower[solved] + m - 1e-9).all() and (y <= spec.upper[solved] - m + 1e-9).all()


def test_summary_records_the_playback_used(tmp_path):
    from embody.demo.run import DemoResult, _write_summary

    files = {"summary": tmp_path / "summary.json"}
    playback = {"profile": "generated", "amplitude": 0.6, "smoothing_hz": 3.0, "joint_margin_deg": 9.0,
                "collision_margin_m": 0.05}
    motion = type("M", (), {"n_frames": 3, "fps": 30.0})()
    _write_summary(DemoResult(tmp_path, files, True, amplitude=0.6, playback=playback), motion)
    data = json.loads(files["summary"].read_text())
    assert data["amplitude"] == 0.6 and data["smoothing_hz"] == 3.0
    assert data["retarget_profile"] == "generated"
    assert data["retarget_margins"] == {"joint_limit_deg": 9.0, "collision_m": 0.05}


@pytest.mark.parametrize("seconds", ["0.5", "nan"])
def test_bad_seconds_exit_2(tmp_path, capsys, seconds):
    assert main(["demo", "--out", str(tmp_path / "o"), "--seconds", seconds]) == 2
    err = capsys.readouterr().err
    assert f"error: --seconds must be at least 1, got {float(seconds)}" in err


def test_out_that_is_a_file_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "--out", str(f)]) == 2
    assert f"error: {f}: --out must be a folder, and this is a file" in capsys.readouterr().err


def test_demo_help_is_fast_and_torch_free():
    code = "import sys, embody.cli, embody.commands.demo, embody.demo.assets; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ}).stdout  # fmt: skip
    assert out.strip() == "False"
