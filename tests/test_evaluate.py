"""`embody evaluate` and the FGD autoencoder (`embody.gesture.fgd`) on small BVH sets."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from embody.cli import main

pytest.importorskip("torch")


@pytest.fixture(scope="module")
def twh(tmp_path_factory):
    """Two short TWH-skeleton takes (cut from the shared samples when present) in a reference folder."""
    from genea_layout import sample_motion

    from embody.motion import write_bvh

    root = tmp_path_factory.mktemp("ref")
    for i in range(2):
        write_bvh(sample_motion(i, 150), root / f"take{i}.bvh")
    return root


@pytest.fixture(scope="module")
def fgd_ckpt(twh, tmp_path_factory):
    from embody.gesture.fgd import train_fgd

    out = tmp_path_factory.mktemp("fgd")
    return train_fgd("configs/model/fgd.yaml", twh, out, max_steps=4)


def _run(args, capsys, process: bool = False):
    """`embody ARGS` in this process (capsys holds what it wrote), or as ``python -m embody`` with
    ``process``: what a user's terminal shows, import-time warnings included."""
    if process:
        proc = subprocess.run([sys.executable, "-m", "embody", *args], capture_output=True, text=True,
                              timeout=300)
        return proc.returncode, proc.stdout, proc.stderr
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_identical_sets_give_fgd_zero(twh, fgd_ckpt, capsys):
    assert main(["evaluate", str(twh), str(twh), "--json", "--fgd-checkpoint", str(fgd_ckpt)]) == 0
    rep = json.loads(capsys.readouterr().out)
    m = rep["metrics"]
    assert m["fgd_latent"] == pytest.approx(0.0, abs=1e-6)
    assert m["fgd_raw"] == pytest.approx(0.0, abs=1e-6)
    assert m["velocity_hellinger"] == 0.0
    assert m["jerk"]["generated"] == m["jerk"]["reference"] > 0
    assert rep["window"] == {"frames": 30, "stride": 15, "joints": 56}
    assert rep["generated"]["windows"] == 2 * 9  # 150 frames: starts 0, 15, ..., 120


def test_noisy_copy_has_larger_fgd_and_jerk(twh, fgd_ckpt, tmp_path, capsys):
    from embody.motion import read_bvh, write_bvh

    rng = np.random.default_rng(0)
    for f in sorted(twh.glob("*.bvh")):
        m = read_bvh(f).copy()
        m.rotations += rng.normal(scale=0.05, size=m.rotations.shape)
        m.euler_hint = None
        write_bvh(m, tmp_path / f.name)
    assert main(["evaluate", str(tmp_path), str(twh), "--json", "--fgd-checkpoint", str(fgd_ckpt)]) == 0
    m = json.loads(capsys.readouterr().out)["metrics"]
    assert m["fgd_latent"] > 1e-4 and m["fgd_raw"] > 1.0  # (a 4-step encoder: small, but not 0)
    assert m["jerk"]["generated"] > 2 * m["jerk"]["reference"]
    assert m["velocity_hellinger"] > 0.1


def test_frozen_pose_has_zero_jerk_and_diversity(twh, tmp_path, capsys):
    from embody.motion import read_bvh, write_bvh

    m = read_bvh(twh / "take0.bvh")
    still = m.slice(0, 1)
    frozen = type(m)(
        m.skeleton,
        m.fps,
        np.repeat(still.root_translation, 90, 0),
        np.repeat(still.rotations, 90, 0),
        None if still.translations is None else np.repeat(still.translations, 90, 0),
    )
    write_bvh(frozen, tmp_path / "frozen.bvh")
    assert main(["evaluate", str(tmp_path), str(twh), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)["metrics"]
    assert m["jerk"]["generated"] == pytest.approx(0.0, abs=1e-9)
    assert m["acceleration"]["generated"] == pytest.approx(0.0, abs=1e-9)
    assert m["diversity"]["generated"] == pytest.approx(0.0, abs=1e-9)
    assert m["fgd_latent"] is None and m["fgd_raw"] > 0


def _beat_take(twh, folder, shift_frames):
    """A take whose elbows pause exactly on the clicks of its WAV (rolled by shift_frames)."""
    from embody.motion import read_bvh, write_bvh

    sr, fps = 16000, 30.0
    rng = np.random.default_rng(3)
    beats = np.cumsum(rng.uniform(0.45, 0.8, size=14)) + 0.5
    dur = beats[-1] + 1.0
    n = int(dur * fps)
    t = np.arange(n) / fps
    phase = np.interp(t, np.concatenate([[0.0], beats, [dur]]), np.arange(len(beats) + 2, dtype=float))
    base = read_bvh(twh / "take0.bvh").slice(0, 1)
    rot = np.repeat(base.rotations, n, 0)
    for j in ("b_l_forearm", "b_r_forearm"):
        rot[:, base.skeleton.index(j), 1] += 0.6 * np.cos(np.pi * phase)
    rot = np.roll(rot, shift_frames, axis=0)
    tr = None if base.translations is None else np.repeat(base.translations, n, 0)
    m = type(base)(base.skeleton, fps, np.repeat(base.root_translation, n, 0), rot, tr)
    folder.mkdir(parents=True, exist_ok=True)
    write_bvh(m, folder / "beat.bvh")
    audio = np.zeros(int(dur * sr))
    for b in beats:
        k = int(b * sr)
        audio[k : k + 400] = 0.5 * rng.normal(size=400) * np.hanning(400)[::-1]
    sf.write(folder / "beat.wav", audio, sr, subtype="PCM_16")


def test_time_shifted_copy_lowers_beat_consistency(twh, tmp_path, capsys):
    _beat_take(twh, tmp_path / "ref", 0)
    _beat_take(twh, tmp_path / "gen", 7)
    assert main(["evaluate", str(tmp_path / "gen"), str(tmp_path / "ref"), "--json"]) == 0
    bc = json.loads(capsys.readouterr().out)["metrics"]["beat_consistency"]
    assert bc["files_generated"] == 1 and bc["files_reference"] == 1
    assert bc["reference"] > 0.8
    assert bc["generated"] < bc["reference"] - 0.3


def test_table_output(twh, capsys):
    assert main(["evaluate", str(twh), str(twh)]) == 0
    out = capsys.readouterr().out
    assert "FGD raw" in out and "jerk m/s^3" in out and "velocity Hellinger" in out


def test_genea_split_folder_is_accepted(twh, tmp_path, capsys):
    d = tmp_path / "val" / "main-agent" / "bvh"
    d.mkdir(parents=True)
    for f in twh.glob("*.bvh"):
        shutil.copy(f, d / f.name)
    assert main(["evaluate", str(twh), str(tmp_path / "val"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["reference"]["files"] == 2


@pytest.mark.parametrize(
    "case, message",
    [
        ("empty", "no BVH files"),
        ("missing", "folder not found"),
        ("skeleton", "lacks"),
        ("short", "window(s) of 30 frames"),
        ("ckpt", "not a readable torch checkpoint"),
    ],
)
def test_bad_input_is_one_error_line_exit_2(twh, tmp_path, capsys, case, message):
    gen = tmp_path / "gen"
    gen.mkdir()
    extra = []
    if case == "missing":
        gen = tmp_path / "nope"
    elif case == "skeleton":
        frames = "\n".join(["0 90 0 0 0 0 0 0 0"] * 40)
        (gen / "walk.bvh").write_text(
            "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation "
            "Xrotation Yrotation\n JOINT Spine\n {\n  OFFSET 0 50 0\n"
            "  CHANNELS 3 Zrotation Xrotation Yrotation\n"
            "  End Site\n  {\n   OFFSET 0 50 0\n  }\n }\n}\n"
            f"MOTION\nFrames: 40\nFrame Time: 0.0333333\n{frames}\n"
        )
    elif case == "short":
        from embody.motion import read_bvh, write_bvh

        write_bvh(read_bvh(twh / "take0.bvh").slice(0, 20), gen / "short.bvh")
    elif case == "ckpt":
        shutil.copy(twh / "take0.bvh", gen / "a.bvh")
        shutil.copy(twh / "take1.bvh", gen / "b.bvh")
        bad = tmp_path / "fgd.pt"
        bad.write_bytes(b"not a checkpoint")
        extra = ["--fgd-checkpoint", str(bad)]
    # in-process: an exception main() does not turn into the error line fails the test as a traceback;
    # one case goes through a real process (the others differ only in which check refuses the input)
    rc, out, err = _run(["evaluate", str(gen), str(twh), *extra], capsys, process=case == "missing")
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], err
    assert "Traceback" not in err


def test_fgd_training_reduces_loss_and_round_trips(twh, tmp_path):
    import torch

    from embody.gesture.fgd import FGD_JOINTS, load_fgd, train_fgd

    path = train_fgd("configs/model/fgd.yaml", twh, tmp_path, max_steps=15)
    ck = torch.load(path, weights_only=True)
    assert ck["final_loss"] < ck["first_loss"]
    assert ck["pose_dim"] == 168 and ck["latent_dim"] == 32 and len(FGD_JOINTS) == 56
    enc = load_fgd(path)
    z = enc.encode(np.zeros((3, 30, 168)))
    assert z.shape == (3, 32) and np.isfinite(z).all()


def test_fgd_bad_config_and_data(tmp_path, twh):
    from embody.gesture.errors import ConfigError
    from embody.gesture.fgd import FGDError, train_fgd

    cfg = tmp_path / "c.yaml"
    cfg.write_text("n_frames: 30\nlearning_rate: 1\n")
    with pytest.raises(ConfigError, match="learning_rate: unknown key"):
        train_fgd(cfg, twh, tmp_path / "o", max_steps=1)
    with pytest.raises(FGDError, match="no BVH files"):
        train_fgd("configs/model/fgd.yaml", tmp_path, tmp_path / "o", max_steps=1)


def test_generated_takes_find_their_speech_in_the_reference_split(twh, tmp_path, capsys):
    _beat_take(twh, tmp_path / "flat", 0)
    split = tmp_path / "val" / "main-agent"
    (split / "bvh").mkdir(parents=True)
    (split / "wav").mkdir()
    shutil.move(tmp_path / "flat" / "beat.bvh", split / "bvh" / "beat.bvh")
    shutil.move(tmp_path / "flat" / "beat.wav", split / "wav" / "beat.wav")
    _beat_take(twh, tmp_path / "gen", 7)
    (tmp_path / "gen" / "beat.wav").unlink()  # generated folder: BVH only
    assert main(["evaluate", str(tmp_path / "gen"), str(tmp_path / "val"), "--json"]) == 0
    bc = json.loads(capsys.readouterr().out)["metrics"]["beat_consistency"]
    assert bc["files_generated"] == 1 and bc["files_reference"] == 1
    assert bc["generated"] < bc["reference"]


def test_fgd_training_leaves_out_the_excluded_takes(twh, tmp_path, capsys):
    """`embody train fgd --exclude exclude.txt` trains on the other takes only, records which were left
    out, and a named list that is missing, or that excludes everything, is a clear error (exit 2)."""
    import torch

    from embody.cli import main
    from embody.gesture.fgd import FGDError, train_fgd

    stems = sorted(p.stem for p in twh.rglob("*.bvh"))
    ex = tmp_path / "exclude.txt"
    ex.write_text(f"# popping joints\n{stems[0]}  # reason\n\n")
    path = train_fgd("configs/model/fgd.yaml", twh, tmp_path / "a", max_steps=2, exclude=ex)
    ck = torch.load(path, weights_only=True)
    assert ck["excluded"] == [stems[0]] and ck["train_files"] == len(stems) - 1
    ex.write_text("\n".join(stems) + "\n")
    with pytest.raises(FGDError, match="all .* in the exclusion list"):
        train_fgd("configs/model/fgd.yaml", twh, tmp_path / "b", max_steps=1, exclude=ex)
    missing = str(tmp_path / "nope.txt")
    code = main(["train", "fgd", "--config", "configs/model/fgd.yaml", "--data", str(twh),
                 "--out", str(tmp_path / "c"), "--max-steps", "1", "--exclude", missing])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "nope.txt: exclusion list not found" in err and "Traceback" not in err
