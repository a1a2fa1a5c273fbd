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

from embody import demo_assets
from embody.cli import main
from embody.demo import OUTPUTS
from embody.demo_assets import DEMO_CHECKPOINT, resolve_checkpoint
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
    from embody.demo_training import build_feature_models

    build_feature_models(tmp_path)
    for part in ("audio_encoder", "text_encoder"):
        new = (tmp_path / part / "model.safetensors").read_bytes()
        assert new == (demo_assets.DEMO_MODEL_DIR / part / "model.safetensors").read_bytes(), part
    assert (tmp_path / "text_encoder" / "tokenizer.json").read_text() == (
        demo_assets.DEMO_MODEL_DIR / "text_encoder" / "tokenizer.json"
    ).read_text()


# ------------------------------------------------------------------------------------- embody demo
@pytest.mark.slow
def test_demo_end_to_end_writes_every_file(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["demo", "--out", str(out), "--seconds", "3"]) == 0
    text = capsys.readouterr().out
    for name in OUTPUTS.values():
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "not human-likeness" in text and "validation  PASSED" in text and "stream      completed" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["validation_passed"] and summary["motion_frames"] == 90
    assert summary["stream"]["ticks"] >= 90 and not summary["stream"]["aborted"]
    assert summary["tracking_error"]["final_max_deg"] < 20
    traj = np.load(out / "trajectory.npz")
    assert traj["positions"].shape[0] == 90 and len(traj["names"]) == traj["positions"].shape[1]
    assert json.loads((out / "validation.json").read_text())["passed"] is True
    lines = (out / "telemetry.jsonl").read_text().splitlines()
    assert "header" in json.loads(lines[0]) and "summary" in json.loads(lines[-1])
    assert (out / "demo.mp4").read_bytes()[4:8] == b"ftyp"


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
    code = "import sys, embody.cli, embody.commands.demo, embody.demo_assets; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ}).stdout  # fmt: skip
    assert out.strip() == "False"
