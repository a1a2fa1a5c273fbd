"""The gesture model on tiny configs: TISA, denoiser, CSMP, diffusion and guidance, training, checkpoints."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from embody.gesture.checkpoint import Normaliser, load_checkpoint  # noqa: E402
from embody.gesture.config import ModelConfig, config_from_dict, load_config  # noqa: E402
from embody.gesture.csmp import CSMP, crossfade_weights, windowed  # noqa: E402
from embody.gesture.denoiser import Denoiser  # noqa: E402
from embody.gesture.diffusion import GaussianDiffusion, chunked, guided, mix_experts  # noqa: E402
from embody.gesture.errors import CheckpointError, ConfigError, GestureError  # noqa: E402
from embody.gesture.tisa import TisaScore, decay_slopes  # noqa: E402
from embody.gesture.train import read_loss_log, train_csmp, train_gesture  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "model" / "tiny.yaml"


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def cfg() -> ModelConfig:
    return load_config(TINY)


def _denoiser(cfg: ModelConfig, seed: int = 0, zero_out: bool = False) -> Denoiser:
    torch.manual_seed(seed)
    m = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.conditioning_dim, cfg.diffusion.steps).eval()
    if not zero_out:  # make the output layer non-zero so tests see the whole network
        torch.nn.init.normal_(m.output.conv.weight, std=0.1)
    return m


# ----------------------------------------------------------------------------------------------- TISA
def test_decay_slopes_match_lda_for_150_frames():
    m = decay_slopes(8, 5, 75)
    np.testing.assert_allclose(m.numpy(), [7.37, 5.00, 3.40, 2.31, 1.57, 1.07, 0.72, 0.49], atol=0.01)


def test_tisa_score_is_toeplitz_and_offset_only():
    s = TisaScore(heads=3, kernels=7, seq_len=40).eval()
    p = s(30)
    assert p.shape == (3, 30, 30)
    for d in (-5, 0, 7):
        diag = torch.diagonal(p, offset=d, dim1=1, dim2=2)
        assert torch.allclose(diag, diag[:, :1].expand_as(diag))
    # the same offsets give the same score at any length
    assert torch.allclose(s(50)[:, 10:40, 10:40], p)


def test_denoiser_is_translation_equivariant(cfg):
    """Shifting the input shifts the output: no absolute positions (interior, away from the edges)."""
    m = _denoiser(cfg)
    g = torch.Generator().manual_seed(1)
    x = torch.randn(1, 160, cfg.motion_dim, generator=g)
    c = torch.randn(1, 160, cfg.conditioning_dim, generator=g)
    t = torch.tensor([7])
    with torch.no_grad():
        full = m(x, t, c)
        shifted = m(x[:, 13:], t, c[:, 13:])
    margin = 40
    np.testing.assert_allclose(
        shifted[0, margin : 147 - margin].numpy(), full[0, 13 + margin : 160 - margin].numpy(), atol=1e-5
    )


def test_denoiser_shapes_and_zero_init(cfg):
    m = _denoiser(cfg, zero_out=True)
    x = torch.randn(2, 37, cfg.motion_dim)
    out = m(x, torch.tensor([0, 19]), torch.randn(2, 37, cfg.conditioning_dim))
    assert out.shape == x.shape and torch.count_nonzero(out) == 0  # last conv starts at zero
    m = _denoiser(cfg)
    assert m(x, torch.tensor([3.5, 1.0]), None).shape == x.shape  # float steps, unconditional


def test_null_conditioning_replaces_dropped_samples(cfg):
    m = _denoiser(cfg)
    x = torch.randn(2, 20, cfg.motion_dim)
    c = torch.randn(2, 20, cfg.conditioning_dim)
    t = torch.tensor([4, 4])
    with torch.no_grad():
        mixed = m(x, t, c, torch.tensor([False, True]))
        cond = m(x, t, c)
        uncond = m(x, t, None)
    assert torch.allclose(mixed[0], cond[0], atol=1e-6) and torch.allclose(mixed[1], uncond[1], atol=1e-6)
    assert not torch.allclose(cond[1], uncond[1])


def test_paper_config_parameter_counts():
    from embody.commands.model import model_info

    info = model_info(REPO / "configs" / "model" / "genea2023.yaml")
    public = model_info(REPO / "configs" / "model" / "genea2023_public_code.yaml")
    assert public["csmp_input_dim"] == 768 and 86e6 < public["csmp_parameters"] < 87e6  # summed input: 86.5 M
    assert (info["residual_blocks"], info["tisa_layers_per_block"], info["conditioning_dim"]) == (15, 3, 1024)
    assert 78e6 < info["denoiser_parameters"] < 84e6  # LDA's gesture settings: ~81 M
    assert 84e6 < info["csmp_parameters"] < 90e6  # two 768-wide 6-layer encoders, ~43.5 M each


# ----------------------------------------------------------------------------------------------- CSMP
def test_csmp_shapes_loss_and_temperature(cfg):
    torch.manual_seed(0)
    m = CSMP(cfg.csmp, cfg.csmp_input_dim, cfg.motion_dim)
    assert math.isclose(float(m.logit_scale.detach().exp()), 1 / 0.07, rel_tol=1e-6)
    s, mo = torch.randn(4, 60, cfg.csmp_input_dim), torch.randn(4, 60, cfg.motion_dim)
    assert m.speech(s).shape == (4, 60, cfg.csmp.embed_dim)
    loss = m.loss(s, mo)
    assert loss.ndim == 0 and 0 < float(loss.detach()) < 10
    assert m.embed_speech(torch.randn(7, cfg.csmp_input_dim)).shape == (7, cfg.csmp.embed_dim)


def test_csmp_windows_cross_fade_without_seams():
    """Overlapping windows: continuous across window edges; no overlap (the public code): a jump."""
    torch.manual_seed(0)
    context = 20

    class PositionSensitive(torch.nn.Module):  # output depends on the position inside the window
        def forward(self, x):
            return x + torch.linspace(0, 5, x.shape[1])[None, :, None]

    x = torch.linspace(0, 1, 95)[:, None]
    smooth = windowed(PositionSensitive(), x, context, hop=10)
    jumps = windowed(PositionSensitive(), x, context, hop=20)
    assert smooth.shape == (95, 1)
    assert float(smooth.diff(dim=0).abs().max()) < 0.6
    assert float(jumps.diff(dim=0).abs().max()) > 4.5
    w = crossfade_weights(20, 10)
    assert torch.allclose(w[:10] + w[10:], torch.ones(10), atol=1e-6)  # hop = context/2 sums to 1


# ------------------------------------------------------------------------------------------ diffusion
def test_schedule_is_linear_and_ddpm_is_exact_on_gaussian_data():
    d = GaussianDiffusion(1000, 1e-4, 0.02)
    assert torch.allclose(d.betas[[0, -1]], torch.tensor([1e-4, 0.02], dtype=torch.float64))
    sigma = 0.5

    def eps(x, t):  # the exact noise predictor for x0 ~ N(0, sigma^2)
        ab = d.alpha_bar[t].float().view(-1, 1, 1)
        return (1 - ab).sqrt() * x / (ab * sigma**2 + 1 - ab)

    x = d.sample(eps, (4, 100, 8), torch.Generator().manual_seed(0))
    assert abs(float(x.std()) - sigma) < 0.02
    x = d.sample(eps, (4, 100, 8), torch.Generator().manual_seed(0), sampler="ddim", k=1000)
    assert abs(float(x.std()) - sigma) < 0.05
    assert d.ddim_timesteps(5) == [0, 250, 500, 749, 999]


def test_guidance_scale_zero_is_the_conditional_model(cfg):
    m = _denoiser(cfg)
    d = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    c = torch.randn(1, 30, cfg.conditioning_dim)
    shape = (1, 30, cfg.motion_dim)
    with torch.no_grad():
        zero = d.sample(guided(m, c, 0.0), shape, torch.Generator().manual_seed(5))
        conditional = d.sample(lambda x, t: m(x, t, c), shape, torch.Generator().manual_seed(5))
        pushed = d.sample(guided(m, c, 2.0), shape, torch.Generator().manual_seed(5))
        x, t = torch.randn(shape), torch.tensor([3])
        batched = guided(m, c, 2.0)(x, t)
        manual = m(x, t, c) + 2.0 * (m(x, t, c) - m(x, t, None))
    assert torch.equal(zero, conditional)
    assert not torch.allclose(pushed, conditional)
    assert torch.allclose(batched, manual, atol=1e-5)


def test_mix_experts_is_the_public_lda_form():
    base = lambda x, t: torch.zeros_like(x)  # noqa: E731
    e1 = lambda x, t: torch.ones_like(x)  # noqa: E731
    assert float(mix_experts(base, [e1], [1.5])(torch.zeros(1, 2, 1), None).mean()) == 1.5


def test_chunked_prediction_matches_full_pass_and_has_no_seam(cfg):
    m = _denoiser(cfg)
    x = torch.randn(1, 300, cfg.motion_dim)
    c = torch.randn(1, 300, cfg.conditioning_dim)
    t = torch.tensor([5])
    with torch.no_grad():
        full = m(x, t, c)
        parts = chunked(m, 120, 40)(x, t, c)
    assert parts.shape == full.shape
    assert float((parts - full).abs().max()) < 1e-4


def test_same_seed_same_sample(cfg):
    m = _denoiser(cfg)
    d = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    c = torch.randn(1, 25, cfg.conditioning_dim)
    runs = [
        d.sample(guided(m, c, 1.0), (1, 25, cfg.motion_dim), torch.Generator().manual_seed(s))
        for s in (3, 3, 4)
    ]
    assert torch.equal(runs[0], runs[1]) and not torch.equal(runs[0], runs[2])


# ------------------------------------------------------------------------------------------- config
def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"config: csmp.widht: unknown key \(did you mean 'width'\?"):
        config_from_dict({"csmp": {"widht": 3}})
    with pytest.raises(ConfigError, match="expected an integer"):
        config_from_dict({"denoiser": {"residual_blocks": "15"}})
    with pytest.raises(ConfigError, match="combine must be 'concat' or 'sum'"):
        config_from_dict({"csmp": {"combine": "mean"}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("csmp: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml: line 2: not valid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="none.yaml: no such model config"):
        load_config(tmp_path / "none.yaml")


def test_sum_combine_has_768_input():
    assert config_from_dict({"csmp": {"combine": "sum"}}).csmp_input_dim == 768
    assert config_from_dict({}).csmp_input_dim == 1536


def test_normaliser_round_trip():
    x = np.random.default_rng(0).standard_normal((50, 3)) * [1, 5, 0] + [0, 2, 7]
    n = Normaliser.fit([x[:20], x[20:]])
    assert n.std[2] == 1.0  # constant dims are left unscaled
    np.testing.assert_allclose(n.decode(n.encode(x)), x, atol=1e-4)
    np.testing.assert_allclose(Normaliser.from_dict(n.to_dict()).mean, n.mean)


# ------------------------------------------------------------------------------------------ training
STEPS = 100  # the toy loss falls to 0.50 of its first logged value by here (0.38 at 150), seeded: fixed


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A toy cache, a CSMP and a gesture model trained on it briefly (shared by the tests below)."""
    from embody.gesture.toy import make_toy_cache

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("toy")
    data = make_toy_cache(root / "data")
    out = root / "out"
    train_csmp(TINY, data, out, max_steps=20, progress=False)
    train_gesture(TINY, data, out, max_steps=STEPS, progress=False)
    return data, out


def test_training_drives_the_loss_down(trained):
    _, out = trained
    csmp = read_loss_log(out / "csmp-loss.jsonl")
    gesture = read_loss_log(out / "gesture-loss.jsonl")
    assert csmp[-1]["loss"] < 0.8 * csmp[0]["loss"]
    assert gesture[0]["loss"] > 0.8  # zero-initialised output: MSE of pure noise ~ 1
    assert gesture[-1]["loss"] < 0.6 * gesture[0]["loss"]
    assert [r["step"] for r in gesture][-1] == STEPS


def test_checkpoint_round_trip_and_resume(trained, tmp_path):
    import shutil

    from embody.gesture.generate import GestureGenerator

    data, out = trained
    ckpt = load_checkpoint(out / "gesture.pt", "gesture")
    assert ckpt["step"] == STEPS and ckpt["config"]["motion_dim"] == 16
    assert ckpt["csmp"]["kind"] == "csmp" and "train_state" not in ckpt["csmp"]
    assert ckpt["skeleton_bvh"].startswith("HIERARCHY") and ckpt["motion_features"]["joints"][0] == "hips"
    gen = GestureGenerator(out / "gesture.pt", device="cpu")
    for k, v in gen.model.state_dict().items():
        assert torch.equal(v, ckpt["model"][k]), k
    # resume continues 10 steps further with the saved optimiser state
    copy = tmp_path / "resume"
    shutil.copytree(out, copy)
    train_gesture(TINY, data, copy, max_steps=STEPS + 10, resume=True, progress=False)
    assert load_checkpoint(copy / "gesture.pt")["step"] == STEPS + 10
    assert read_loss_log(copy / "gesture-loss.jsonl")[-1]["step"] == STEPS + 10


def test_sample_to_motion_on_training_skeleton(trained):
    from embody.gesture.features import SpeechFeatures
    from embody.gesture.generate import GestureGenerator

    _, out = trained
    gen = GestureGenerator(out / "gesture.pt", device="cpu")
    r = np.random.default_rng(0)
    sp = SpeechFeatures(r.standard_normal((200, 32)).astype(np.float32), np.zeros((200, 32), np.float32))
    a = gen.sample(sp, sp, seed=2, sampler="ddim", steps=4)
    b = gen.sample(sp, sp, seed=2, sampler="ddim", steps=4)
    assert a.features.shape == (200, 16) and np.array_equal(a.features, b.features)
    motion = gen.to_motion(a)
    assert motion.n_frames == 200 and motion.fps == 30.0
    assert motion.skeleton.names == ["hips", "spine", "head", "r_arm", "l_arm"]


def test_bad_checkpoints(tmp_path, trained):
    _, out = trained
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt: not a readable checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(CheckpointError, match="a 'csmp' checkpoint, expected a 'gesture' one"):
        load_checkpoint(out / "csmp.pt", "gesture")
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")


def test_gesture_training_needs_csmp(tmp_path, trained):
    data, _ = trained
    with pytest.raises(GestureError, match="run `embody train csmp` first"):
        train_gesture(TINY, data, tmp_path, max_steps=1, progress=False)


@pytest.mark.slow
def test_torchrun_ddp_uses_the_same_code_path(trained, tmp_path):
    """Two CPU processes (gloo) through torchrun: the environment switches DDP on, nothing else changes."""
    import os
    import subprocess
    import sys

    data, out = trained
    script = tmp_path / "run.py"
    script.write_text(
        "import torch\n"
        "from embody.gesture.train import train_gesture\n"
        "torch.set_num_threads(1)\n"
        f"train_gesture({str(TINY)!r}, {str(data)!r}, {str(tmp_path / 'ddp')!r},\n"
        f"              csmp_checkpoint={str(out / 'csmp.pt')!r}, max_steps=10, progress=False)\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", str(script)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_checkpoint(tmp_path / "ddp" / "gesture.pt")["step"] == 10
    assert [r["step"] for r in read_loss_log(tmp_path / "ddp" / "gesture-loss.jsonl")] == [10]


def test_separate_models_guidance_public_lda_form(trained, tmp_path):
    """'separate' guidance: a conditional model mixed with an unconditional one trained on its own."""
    from embody.gesture.features import SpeechFeatures
    from embody.gesture.generate import GestureGenerator

    data, out = trained
    base = load_config(TINY).to_dict()
    cond_cfg = config_from_dict({**base, "diffusion": {**base["diffusion"], "guidance": "separate"}})
    uncond = {**cond_cfg.to_dict(), "denoiser": {**base["denoiser"], "conditional": False}}
    uncond_cfg = config_from_dict(uncond)
    assert uncond_cfg.denoiser_cond_dim == 0
    csmp = out / "csmp.pt"
    train_gesture(cond_cfg, data, tmp_path / "c", csmp_checkpoint=csmp, max_steps=3, progress=False)
    train_gesture(uncond_cfg, data, tmp_path / "u", csmp_checkpoint=csmp, max_steps=3, progress=False)
    gen = GestureGenerator(tmp_path / "c" / "gesture.pt", device="cpu")
    r = np.random.default_rng(0)
    sp = SpeechFeatures(r.standard_normal((50, 32)).astype(np.float32), np.zeros((50, 32), np.float32))
    with pytest.raises(GestureError, match="needs the unconditional model"):
        gen.sample(sp, sp, seed=1)
    only = gen.sample(sp, sp, seed=1, guidance_scale=0.0).features
    partner = GestureGenerator(tmp_path / "u" / "gesture.pt", device="cpu")
    with pytest.raises(CheckpointError, match="not an unconditional model"):
        gen.set_unconditional(gen)
    gen.set_unconditional(partner)
    mixed0 = gen.sample(sp, sp, seed=1, guidance_scale=0.0).features
    mixed = gen.sample(sp, sp, seed=1, guidance_scale=1.5).features
    np.testing.assert_array_equal(only, mixed0)  # scale 0 is the conditional model here too
    assert not np.allclose(mixed, only)


def test_time_stretch_resamples_and_scales_root_deltas():
    from embody.gesture.train import stretched_window

    r = np.random.default_rng(0)
    raw = np.cumsum(r.standard_normal((400, 5)), axis=0)
    raw[:, 4] = 0.1  # a constant root delta (m per frame)
    norm = Normaliser.fit([raw + r.standard_normal(raw.shape) * [0, 0, 0, 0, 0.01]])
    motion = norm.encode(raw)
    cond = np.arange(400, dtype=np.float32)[:, None] * np.ones((1, 3), np.float32)
    x, c = stretched_window(motion, cond, 100, 1.0, np.random.default_rng(1), np.array([4]), norm)
    s = int(c[0, 0])
    np.testing.assert_array_equal(x, motion[s : s + 100])
    x, c = stretched_window(motion, cond, 100, 1.1, np.random.default_rng(1), np.array([4]), norm)
    np.testing.assert_allclose(np.diff(c[:, 0]), 109 / 99, rtol=1e-4)  # 110 source frames into 100
    np.testing.assert_allclose(norm.decode(x)[:, 4], 0.1 * 109 / 99, rtol=1e-4)  # faster: bigger steps


def test_clip_x0_keeps_an_untrained_model_bounded_and_is_neutral_otherwise():
    from embody.gesture.diffusion import clip_denoised

    d = GaussianDiffusion(100, 0.0074, 0.78)  # LDA's gesture schedule: abar_N ~ 1e-22
    zero = lambda x, t: torch.zeros_like(x)  # noqa: E731  (a freshly initialised denoiser)
    shape = (1, 50, 4)
    wild = d.sample(zero, shape, torch.Generator().manual_seed(0))
    tame = d.sample(clip_denoised(d, zero, 5.0), shape, torch.Generator().manual_seed(0))
    assert float(wild.abs().max()) > 1e6 and float(tame.abs().max()) < 10
    sigma = 0.5
    d2 = GaussianDiffusion(1000, 1e-4, 0.02)

    def exact(x, t):
        ab = d2.alpha_bar[t].float().view(-1, 1, 1)
        return (1 - ab).sqrt() * x / (ab * sigma**2 + 1 - ab)

    x, t = torch.randn(2, 30, 3), torch.tensor([10, 900])
    assert torch.allclose(clip_denoised(d2, exact, 1e6)(x, t), exact(x, t), atol=1e-4)
    assert clip_denoised(d2, exact, 0.0) is exact


def test_mirrored_takes_share_speech_and_normaliser_streams(tmp_path):
    from embody.gesture import dataset

    r = np.random.default_rng(0)
    dataset.write_meta(tmp_path, motion_dim=3, feature_dim=4)
    s = {k: r.standard_normal((30, 4)) for k in dataset.STREAMS}
    dataset.write_take(tmp_path, "a", motion=r.standard_normal((30, 3)), **s)
    dataset.write_take(tmp_path, "a_mirrored", motion=r.standard_normal((30, 3)), **s)
    dataset.write_take(tmp_path, "b_mirrored", motion=r.standard_normal((30, 3)), **s)  # no twin
    _, takes = dataset.load_cache(tmp_path, speech_dtype=np.float16)
    a, am, bm = takes
    assert am.speaker_audio is a.speaker_audio and a.speaker_audio.dtype == np.float16
    assert bm.speaker_audio is not a.speaker_audio
    x = r.standard_normal((5000, 3)) * [1, 3, 1e-3] + [5, -2, 1e3]
    n = Normaliser.fit(iter([x[:1234], x[1234:]]))
    np.testing.assert_allclose(n.mean, x.mean(0), rtol=1e-6)
    np.testing.assert_allclose(n.std, x.std(0), rtol=1e-4)


def test_validation_loss_is_logged_and_best_checkpoint_kept(tmp_path):
    from embody.gesture.toy import make_toy_cache

    data = make_toy_cache(tmp_path / "data", n_takes=2, val_takes=2, n_frames=130)
    cfg = load_config(TINY).to_dict()
    cfg["train"].update(save_every=10)
    cfg = config_from_dict(cfg)
    train_csmp(cfg, data, tmp_path / "out", max_steps=10, progress=False)
    train_gesture(cfg, data, tmp_path / "out", max_steps=20, progress=False)
    for kind in ("csmp", "gesture"):
        log = read_loss_log(tmp_path / "out" / f"{kind}-loss.jsonl")
        vals = [r["val_loss"] for r in log if "val_loss" in r]
        assert vals and all(math.isfinite(v) for v in vals)
        assert load_checkpoint(tmp_path / "out" / f"{kind}-best.pt", kind)["step"] in (10, 20)


class _Payload:
    def __reduce__(self):
        return (print, ("code ran",))


def test_checkpoint_with_pickled_code_is_refused(tmp_path):
    from embody.gesture.checkpoint import CHECKPOINT_FORMAT

    bad = tmp_path / "evil.pt"
    payload = {"format": CHECKPOINT_FORMAT, "config": {}, "model": {}, "normalisers": {}, "x": _Payload()}
    torch.save(payload, bad)
    with pytest.raises(CheckpointError, match="evil.pt: not a readable checkpoint"):
        load_checkpoint(bad)


# ----------------------------------------------------------------------------------- x0 prediction
def test_x0_prediction_converts_to_the_true_noise_and_samples_gaussian_data_exactly():
    """An x0 model seen through ``as_eps_model`` is an eps model: the oracle clean sample gives back the
    true noise, and the exact posterior-mean x0 predictor samples N(0, sigma^2) like the eps oracle."""
    d = GaussianDiffusion(1000, 1e-4, 0.02)
    x0, noise = torch.randn(3, 40, 5), torch.randn(3, 40, 5)
    t = torch.tensor([0, 500, 999])
    xt = d.q_sample(x0, t, noise)
    oracle = d.as_eps_model(lambda x, tt, c=None, dr=None: x0, "x0")
    assert torch.allclose(oracle(xt, t), noise, atol=2e-3)
    assert d.as_eps_model(oracle, "eps") is oracle
    with pytest.raises(ValueError, match="prediction"):
        d.as_eps_model(oracle, "v")
    sigma = 0.5

    def x0_mean(x, tt, c=None, dr=None):  # E[x0 | x_t] for x0 ~ N(0, sigma^2)
        ab = d.alpha_bar[tt].float().view(-1, 1, 1)
        return ab.sqrt() * sigma**2 * x / (ab * sigma**2 + 1 - ab)

    eps_fn = d.as_eps_model(x0_mean, "x0")
    x = d.sample(lambda x, tt: eps_fn(x, tt), (4, 100, 8), torch.Generator().manual_seed(0))
    assert abs(float(x.std()) - sigma) < 0.02


def test_x0_model_trains_on_the_clean_motion_and_generates(tmp_path):
    """``diffusion.prediction: x0`` changes the loss target (not the noise), the checkpoint says so,
    and the generator samples with it; a perfect x0 predictor has zero loss under DenoiserLoss."""
    import yaml

    from embody.gesture.generate import GestureGenerator
    from embody.gesture.toy import make_toy_cache
    from embody.gesture.train import DenoiserLoss

    d = GaussianDiffusion(10, 1e-3, 0.2)
    x0 = torch.randn(2, 20, 3)

    class Oracle(torch.nn.Module):
        def forward(self, x, t, c, dr):
            return x0

    args = (x0, None, torch.tensor([1, 8]), torch.randn(2, 20, 3), None)
    assert float(DenoiserLoss(Oracle(), d, "x0")(*args)) == 0.0
    assert float(DenoiserLoss(Oracle(), d, "eps")(*args)) > 0.5

    raw = yaml.safe_load(TINY.read_text())
    raw["diffusion"]["prediction"] = "x0"
    conf = tmp_path / "tiny_x0.yaml"
    conf.write_text(yaml.safe_dump(raw))
    data = make_toy_cache(tmp_path / "data")
    out = tmp_path / "out"
    train_csmp(conf, data, out, max_steps=10, progress=False)
    train_gesture(conf, data, out, max_steps=60, progress=False)
    log = read_loss_log(out / "gesture-loss.jsonl")
    assert log[-1]["loss"] < log[0]["loss"]
    gen = GestureGenerator(out / "gesture.pt", device="cpu")
    assert gen.cfg.diffusion.prediction == "x0"
    from embody.gesture.features import SpeechFeatures

    r = np.random.default_rng(0)
    sp = SpeechFeatures(r.standard_normal((90, 32)).astype(np.float32), np.zeros((90, 32), np.float32))
    s = gen.sample(sp, sp, seed=1, sampler="ddim", steps=4)
    assert s.features.shape == (90, 16) and np.isfinite(s.features).all()
    with pytest.raises(ConfigError, match="prediction"):
        raw["diffusion"]["prediction"] = "v"
        config_from_dict(raw, "x").validate()


def test_velocity_loss_penalises_jitter_more_than_an_equally_large_smooth_error(tmp_path):
    """train.velocity_loss_weight adds MSE of frame differences: a per-frame alternating error and a
    constant offset of the same size cost the same plain MSE, but the jitter costs 1 + 4w times as much
    with the velocity term (its differences are twice its size), the offset nothing extra. Needs x0."""
    import yaml

    from embody.gesture.train import DenoiserLoss

    d = GaussianDiffusion(10, 1e-3, 0.2)
    x0 = torch.randn(2, 40, 3)
    sign = (-1.0) ** torch.arange(40).view(1, 40, 1)

    class Fixed(torch.nn.Module):
        def __init__(self, out):
            super().__init__()
            self.out = out

        def forward(self, x, t, c, dr):
            return self.out

    args = (x0, None, torch.tensor([1, 8]), torch.randn(2, 40, 3), None)
    jitter, offset = Fixed(x0 + 0.1 * sign), Fixed(x0 + 0.1)
    plain = [float(DenoiserLoss(m, d, "x0")(*args)) for m in (jitter, offset)]
    assert plain[0] == pytest.approx(plain[1]) == pytest.approx(0.01)
    vel = [float(DenoiserLoss(m, d, "x0", velocity=2.0)(*args)) for m in (jitter, offset)]
    assert vel[0] == pytest.approx(0.01 * (1 + 2.0 * 4), rel=1e-4) and vel[1] == pytest.approx(0.01)
    raw = yaml.safe_load(TINY.read_text())
    raw["train"]["velocity_loss_weight"] = 1.0
    with pytest.raises(ConfigError, match="velocity_loss_weight needs diffusion.prediction: x0"):
        config_from_dict(raw, "x")
    raw["diffusion"]["prediction"] = "x0"
    assert config_from_dict(raw, "x").train.velocity_loss_weight == 1.0
    raw["train"]["velocity_loss_weight"] = -1.0
    with pytest.raises(ConfigError, match="velocity_loss_weight must be >= 0"):
        config_from_dict(raw, "x")
