"""``embody train``, ``embody model-info`` and ``embody generate`` end to end on tiny models."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
sf = pytest.importorskip("soundfile")

from embody.cli import main  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TINY = str(REPO / "configs" / "model" / "tiny.yaml")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_models):
    from embody.gesture.toy import make_toy_cache

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("cli")
    audio_model, text_model = tiny_models
    data = make_toy_cache(root / "data")
    out = root / "runs"
    assert main(["train", "csmp", "--config", TINY, "--data", str(data), "--out", str(out),
                 "--max-steps", "5", "--no-progress", "--device", "cpu"]) == 0  # fmt: skip
    assert main(["train", "gesture", "--config", TINY, "--data", str(data), "--out", str(out),
                 "--max-steps", "10", "--no-progress", "--device", "cpu"]) == 0  # fmt: skip
    wav = root / "speech.wav"
    sf.write(
        str(wav), (0.1 * np.random.default_rng(0).standard_normal(int(4.2 * 44100))).astype(np.float32), 44100
    )
    tsv = root / "speech.tsv"
    tsv.write_text("0.2\t0.7\thello there\n1.0\t1.8\trobots move\n")
    return {"root": root, "ckpt": out / "gesture.pt", "wav": wav, "tsv": tsv,
            "models": ["--audio-model", str(audio_model), "--text-model", str(text_model)]}  # fmt: skip


def test_model_info_json_keys(capsys):
    code, out, _ = _run(capsys, "model-info", str(REPO / "configs" / "model" / "genea2023.yaml"), "--json")
    info = json.loads(out)
    assert code == 0
    for key in ("csmp_parameters", "denoiser_parameters", "residual_blocks", "tisa_layers_per_block",
                "conditioning_dim", "motion_dim", "diffusion_steps"):  # fmt: skip
        assert key in info
    assert info["residual_blocks"] == 15 and info["diffusion_steps"] == 100


def test_model_info_of_checkpoint(capsys, setup):
    code, out, _ = _run(capsys, "model-info", str(setup["ckpt"]), "--json")
    info = json.loads(out)
    assert code == 0 and info["kind"] == "gesture" and info["step"] == 10 and info["motion_dim"] == 16


def test_generate_writes_bvh_as_long_as_the_speech(capsys, setup, tmp_path):
    from embody.motion import read_bvh

    out = tmp_path / "out.bvh"
    code, _, err = _run(capsys, "generate", str(setup["wav"]), "--transcript", str(setup["tsv"]),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(out), "--device", "cpu",
                        "--sampler", "ddim", "--steps", "4", *setup["models"])  # fmt: skip
    assert code == 0, err
    motion = read_bvh(out)
    assert motion.n_frames == 126 and motion.fps == pytest.approx(30.0)  # 4.2 s at 30 fps
    assert motion.skeleton.names == ["hips", "spine", "head", "r_arm", "l_arm"]
    # with an interlocutor, the same seed: a different (conditioned) result of the same length
    out2 = tmp_path / "out2.bvh"
    code, _, err = _run(capsys, "generate", str(setup["wav"]), "--transcript", str(setup["tsv"]),
                        "--interlocutor-audio", str(setup["wav"]),
                        "--interlocutor-transcript", str(setup["tsv"]),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(out2), "--device", "cpu",
                        "--sampler", "ddim", "--steps", "4", *setup["models"])  # fmt: skip
    assert code == 0, err
    assert read_bvh(out2).n_frames == 126


def _tsv(folder: Path, text: str) -> Path:
    path = folder / "late.tsv"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda d, s: ["--transcript", str(d / "none.tsv")], "none.tsv: --transcript file not found"),
        (lambda d, s: ["--transcript", str(s["wav"])], "transcript is not UTF-8 text|binary"),
        (lambda d, s: ["--transcript", str(s["tsv"]), "--steps", "0"], "--steps must be >= 1"),
        (lambda d, s: ["--transcript", str(s["tsv"]), "--interlocutor-transcript", str(s["tsv"])],
         "--interlocutor-transcript needs --interlocutor-audio"),
        (lambda d, s: ["--transcript", str(_tsv(d, "0.2\t0.7\thello\n3.0\t9.5\tlater\n"))],
         r"late.tsv \(--transcript\): word 'later' ends at 9.5 s, after the 4.20 s of audio"),
        (lambda d, s: ["--transcript", str(_tsv(d, "0.2\t0.9\thello\n0.5\t1.2\tthere\n"))],
         r"\(--transcript\): word 'there' starts at 0.5 s, before 'hello' ends at 0.9 s"),
        (lambda d, s: ["--transcript", str(s["tsv"]), "--interlocutor-audio", str(s["wav"]),
                       "--interlocutor-transcript", str(_tsv(d, "0.1\t12\tlong\n"))],
         r"\(--interlocutor-transcript\): word 'long' ends at 12 s"),
    ],
)  # fmt: skip
def test_generate_bad_inputs_exit_2(capsys, setup, tmp_path, make, match):
    code, _, err = _run(capsys, "generate", str(setup["wav"]), *make(tmp_path, setup),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(tmp_path / "o.bvh"),
                        *setup["models"])  # fmt: skip
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert __import__("re").search(match, err), err


def test_generate_bad_audio_and_checkpoint_exit_2(capsys, setup, tmp_path):
    bad = tmp_path / "bad.wav"
    bad.write_text("not audio\n" * 20)
    code, _, err = _run(capsys, "generate", str(bad), "--transcript", str(setup["tsv"]),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(tmp_path / "o.bvh"),
                        *setup["models"])  # fmt: skip
    assert code == 2 and "bad.wav: not readable as audio" in err
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 10)
    code, _, err = _run(capsys, "generate", str(setup["wav"]), "--transcript", str(setup["tsv"]),
                        "--checkpoint", str(junk), "-o", str(tmp_path / "o.bvh"))  # fmt: skip
    assert code == 2 and "junk.pt: not a readable checkpoint" in err
    code, _, err = _run(capsys, "generate", str(setup["wav"]), "--transcript", str(setup["tsv"]),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(tmp_path / "o.txt"))  # fmt: skip
    assert code == 2 and "must be a .bvh" in err


def test_generate_missing_feature_model_names_it(capsys, setup, tmp_path):
    code, _, err = _run(capsys, "generate", str(setup["wav"]), "--transcript", str(setup["tsv"]),
                        "--checkpoint", str(setup["ckpt"]), "-o", str(tmp_path / "o.bvh"))  # fmt: skip
    assert code == 2 and "facebook/data2vec-audio-base-960h" in err and "huggingface-cli download" in err


def test_train_bad_inputs_exit_2(capsys, tmp_path):
    code, _, err = _run(capsys, "train", "csmp", "--config", TINY)
    assert code == 2 and "needs --data" in err
    code, _, err = _run(capsys, "train", "gesture", "--config", TINY, "--data", str(tmp_path / "nodata"))
    assert code == 2 and "data cache folder not found" in err
    code, _, err = _run(
        capsys, "train", "csmp", "--config", str(tmp_path / "no.yaml"), "--data", str(tmp_path)
    )
    assert code == 2 and "no.yaml: no such model config" in err
    code, _, err = _run(
        capsys, "train", "csmp", "--config", TINY, "--data", str(tmp_path), "--max-steps", "0"
    )
    assert code == 2 and "--max-steps must be >= 1" in err
    code, _, err = _run(capsys, "model-info", str(tmp_path / "none.yaml"))
    assert code == 2 and "none.yaml: no such model config" in err
    code, _, err = _run(
        capsys, "train", "gesture", "--config", TINY, "--data", str(tmp_path), "--exclude", str(tmp_path)
    )
    assert code == 2 and "--exclude is for `embody train fgd`" in err
    import yaml

    for change, message in (
        ({"diffusion": {"prediction": "v"}}, "diffusion.prediction must be 'eps' or 'x0'"),
        ({"train": {"velocity_loss_weight": 1.0}}, "velocity_loss_weight needs diffusion.prediction: x0"),
    ):
        raw = yaml.safe_load(Path(TINY).read_text())
        for section, values in change.items():
            raw[section].update(values)
        bad = tmp_path / "bad.yaml"
        bad.write_text(yaml.safe_dump(raw))
        code, _, err = _run(capsys, "train", "gesture", "--config", str(bad), "--data", str(tmp_path))
        assert code == 2 and message in err and err.startswith("error:") and "Traceback" not in err, err


def test_generate_motion_from_arrays(setup):
    """The in-process API (for `embody serve`): samples + rate and a list of Word, no files."""
    from embody.gesture.errors import FeatureError
    from embody.gesture.features import Word
    from embody.gesture.generate import GestureGenerator

    gen = GestureGenerator(setup["ckpt"], "cpu", setup["models"][1], setup["models"][3])
    samples = (0.1 * np.random.default_rng(1).standard_normal((2 * 22050, 2))).astype(np.float32)
    motion = gen.generate_motion((samples, 22050), [Word(0.1, 0.6, "hello")], sampler="ddim", steps=3)
    assert motion.n_frames == 60 and motion.fps == 30.0
    with pytest.raises(FeatureError, match="expected finite"):
        gen.generate_motion((np.zeros(0, np.float32), 16000), [])


def test_train_dry_run_prints_the_paper_length_and_last_step_lr(capsys):
    import yaml

    from embody.gesture.train import lr_lambda

    paper = REPO / "configs" / "model" / "genea2023.yaml"
    assert yaml.safe_load(paper.read_text())["train"]["max_steps"] == 387400  # the paper's 387.4k steps
    code, out, _ = _run(capsys, "train", "gesture", "--config", str(paper), "--dry-run")
    assert code == 0 and "387400 steps" in out
    # the printed rate is the one the optimiser uses for its last step: torch's scheduler there. It is
    # built as resumed one step before (``last_epoch``) and stepped once: LambdaLR's rate is
    # lambda(last_epoch), so that is the state 387399 steps from the start leave, in one step
    model = torch.nn.Linear(1, 1)
    opt = torch.optim.Adam(model.parameters(), lr=6e-4)
    opt.param_groups[0]["initial_lr"] = 6e-4  # what a scheduler resumed from a checkpoint finds
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(3000, 0.99995, 10), last_epoch=387400 - 3)
    opt.step()  # (no gradients: nothing moves; torch warns about a scheduler stepped before its optimiser)
    sched.step()
    assert sched.last_epoch == 387400 - 1  # optimiser step 387400 (1-based) uses this rate
    last = sched.get_last_lr()[0]
    assert f"lr at the last step (step 387400) {last:.4g}" in out and 0.14 < last / 6e-4 < 0.15
    code, out, _ = _run(
        capsys, "train", "gesture", "--config", str(paper), "--dry-run", "--max-steps", "200000"
    )
    assert code == 0 and "200000 steps" in out and "0.368 x lr" in out
    code, _, err = _run(capsys, "train", "fgd", "--config", str(paper), "--dry-run")
    assert code == 2 and err.startswith("error: --dry-run is for")


@pytest.mark.parametrize(
    "change, message",
    [
        ({"train": {"max_step": 10}}, "train.max_step: unknown key (did you mean 'max_steps'?"),
        ({"csmp": {"hedas": 8}}, "csmp.hedas: unknown key (did you mean 'heads'?"),
        ({"diffusoin": {"steps": 10}}, "diffusoin: unknown key (did you mean 'diffusion'?"),
        ({"denoiser": {"dropout": 1.5}}, "denoiser.dropout: 1.5 is out of range [0, 1]"),
        ({"train": {"lr": 0.0}}, "train.lr: 0.0 is out of range (0, inf)"),
        ({"train": {"max_steps": 0}}, "train.max_steps: 0 is out of range [1, inf)"),
        ({"diffusion": {"guidance_scale": -1.0}}, "diffusion.guidance_scale: -1.0 is out of range [0, inf)"),
        ({"train": {"decay_gamma": 1.5}}, "train.decay_gamma: 1.5 is out of range (0, 1]"),
        ({"denoiser": {"residual_blocks": "15"}}, "denoiser.residual_blocks: expected an integer, got '15'"),
    ],
)  # fmt: skip
def test_a_typo_or_out_of_range_value_in_a_model_config_is_exit_2_naming_the_key(
    capsys, tmp_path, change, message
):
    import yaml

    raw = yaml.safe_load((REPO / "configs" / "model" / "genea2023.yaml").read_text())
    for section, values in change.items():
        raw.setdefault(section, {}).update(values)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    code, _, err = _run(capsys, "train", "gesture", "--config", str(bad), "--dry-run")
    assert code == 2 and err.startswith(f"error: {bad}: ") and len(err.strip().splitlines()) == 1, err
    assert message in err, err


@pytest.mark.parametrize(
    "words, match",
    [
        ("0.2\t0.7\thello\n3.0\t9.5\tlater\n", "word 'later' ends at 9.5 s, after the 4.20 s of audio"),
        ("0.2\t0.9\thello\n0.5\t1.2\tthere\n", "word 'there' starts at 0.5 s, before 'hello' ends at 0.9 s"),
    ],
)
def test_perform_refuses_the_same_transcripts_before_generating(capsys, setup, tmp_path, words, match):
    """perform runs generate's transcript check before any model is loaded (a bogus checkpoint path is
    never reached), so the error comes at once, not after the generation."""
    code, _, err = _run(capsys, "perform", str(setup["wav"]), "--transcript", str(_tsv(tmp_path, words)),
                        "--robot", "op3", "--checkpoint", str(tmp_path / "never-loaded.pt"))  # fmt: skip
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "(--transcript)" in err and match in err, err


def test_a_bvh_or_random_bytes_as_checkpoint_says_what_the_file_is(capsys, tmp_path):
    import torch

    bvh = tmp_path / "take.bvh"
    bvh.write_text("HIERARCHY\nROOT body_world\n{\n  OFFSET 0 0 0\n}\nMOTION\nFrames: 0\n")
    noise = tmp_path / "noise.pt"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    pickled = tmp_path / "pickled.pt"
    torch.save({"weights": np.zeros(3)}, pickled)  # a numpy array: a pickled global, not plain data
    cases = [(bvh, "a BVH motion file"), (noise, "unrecognised binary data"),
             (pickled, "a torch file that holds pickled Python objects (numpy")]  # fmt: skip
    for path, what in cases:
        for argv in (["model-info", str(path)], ["generate", str(REPO / "embody/assets/demo/speech.wav"),
                     "--transcript", str(REPO / "embody/assets/demo/speech.tsv"), "--checkpoint", str(path),
                     "-o", str(tmp_path / "o.bvh")]):  # fmt: skip
            code, _, err = _run(capsys, *argv)
            assert code == 2 and len(err.strip().splitlines()) == 1, err
            assert err.startswith(f"error: {path}: not a readable checkpoint: {what}"), err
            assert "weights_only" not in err


def test_generation_shows_a_progress_bar_of_the_denoising_steps(capsys, setup):
    from embody.gesture.generate import GestureGenerator

    audio, text = setup["models"][1], setup["models"][3]
    gen = GestureGenerator(setup["ckpt"], "cpu", audio, text)
    capsys.readouterr()
    gen.generate_motion(setup["wav"], setup["tsv"], sampler="ddim", steps=4, progress=True)
    err = capsys.readouterr().err
    assert "generate 126 frames (4.2 s of speech)" in err and "4/4" in err
    gen.generate_motion(setup["wav"], setup["tsv"], sampler="ddim", steps=4)
    assert capsys.readouterr().err == ""  # off by default (the server, the API)
