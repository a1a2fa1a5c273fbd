"""The paper configuration (configs/model/genea2023.yaml) on a GPU: training and sampling speed, memory.

Run on a CUDA machine from the repository root: ``python -m bench.gpu_paper_config [--quick]``.
Random data and random weights of the real shapes (speed does not depend on the values): the
denoiser (~81 M) and CSMP (~87 M) at the paper's sizes, and data2vec audio/text base built from their
default configs (the pretrained weights are not needed to time them). Measures, with CUDA
synchronisation and medians:

- denoiser training steps/s: batch 80 x 150 frames, Adam, grad clipping, bf16 autocast;
- CSMP training steps/s: batch 64 x 500 frames, AdamW, bf16 autocast;
- sampling real-time factor for 10 s and 60 s of speech: DDPM 100 steps and DDIM 20 steps, guided;
- data2vec feature extraction real-time factor for 60 s of audio / a 60 s transcript;
- peak GPU memory of each.

Writes the section "gesture-gpu" of docs/BENCHMARKS.md and, when ``$OUT`` is set,
``$OUT/gpu_paper_config.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from embody.gesture.config import load_config  # noqa: E402
from embody.gesture.csmp import CSMP  # noqa: E402
from embody.gesture.denoiser import Denoiser  # noqa: E402
from embody.gesture.diffusion import GaussianDiffusion, chunked, guided  # noqa: E402
from embody.gesture.train import CSMPLoss, DenoiserLoss  # noqa: E402


def _sync() -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def timed(fn, runs: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    _sync()
    out = []
    for _ in range(runs):
        _sync()
        t0 = time.perf_counter()
        fn()
        _sync()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def peak_reset() -> None:
    if torch.cuda.is_available():
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()


def peak_gib() -> float:
    return torch.cuda.max_memory_allocated() / 2**30 if torch.cuda.is_available() else 0.0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "model" / "genea2023.yaml")
    ap.add_argument(
        "--dry-run-cpu", action="store_true", help="check the script on a CPU (tiny config); no report"
    )
    args = ap.parse_args()
    if not torch.cuda.is_available() and not args.dry_run_cpu:
        print("gpu_paper_config: no CUDA device; nothing measured", file=sys.stderr)
        return 1
    dev = torch.device("cuda" if torch.cuda.is_available() and not args.dry_run_cpu else "cpu")
    torch.backends.cuda.matmul.allow_tf32 = True
    torch.backends.cudnn.allow_tf32 = True
    runs = 3 if args.quick else 10
    cfg = load_config(args.config)
    name = torch.cuda.get_device_name(0) if dev.type == "cuda" else "cpu (dry run)"
    res: dict[str, object] = {"device": name, "config": cfg.name, "torch": torch.__version__}
    bf16 = torch.autocast(dev.type, dtype=torch.bfloat16, enabled=dev.type == "cuda")

    # ---- denoiser training
    torch.manual_seed(0)
    diffusion = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    den = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.conditioning_dim, cfg.diffusion.steps).to(dev)
    res["denoiser_parameters"] = sum(p.numel() for p in den.parameters())
    loss_mod = DenoiserLoss(den, diffusion).train()
    opt = torch.optim.Adam(den.parameters(), lr=1e-4)
    b, w = cfg.train.batch_size, cfg.train.window
    batch = (
        torch.randn(b, w, cfg.motion_dim, device=dev),
        torch.randn(b, w, cfg.conditioning_dim, device=dev),
        torch.randint(0, diffusion.steps, (b,), device=dev),
        torch.randn(b, w, cfg.motion_dim, device=dev),
        torch.rand(b, device=dev) < 0.1,
    )

    def den_step():
        with bf16:
            loss = loss_mod(*batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(den.parameters(), cfg.train.grad_clip)
        opt.step()

    peak_reset()
    t = timed(den_step, runs)
    res["denoiser_train"] = {"batch": [b, w], "step_s": t, "steps_per_s": 1 / t, "peak_gib": peak_gib()}
    opt = loss_mod = None  # free the optimiser state before sampling

    # ---- sampling
    den.eval()
    res["sampling"] = []
    for seconds in (10, 60):
        frames = int(seconds * 30)
        cond = torch.randn(1, frames, cfg.conditioning_dim, device=dev)
        net = chunked(den, cfg.generate.chunk_frames, cfg.generate.chunk_overlap)
        fn = guided(net, cond, cfg.diffusion.guidance_scale)
        for sampler, k in (("ddpm", None), ("ddim", cfg.diffusion.ddim_steps)):
            peak_reset()

            def run(sampler=sampler, k=k, fn=fn, frames=frames):
                with torch.no_grad(), bf16:
                    diffusion.sample(
                        fn, (1, frames, cfg.motion_dim), torch.Generator().manual_seed(0), dev, sampler, k
                    )

            ts = timed(run, max(1, runs // 3), warmup=1)
            res["sampling"].append({"seconds": seconds, "sampler": sampler, "steps": k or diffusion.steps,
                                    "wall_s": ts, "rtf": seconds / ts, "peak_gib": peak_gib()})  # fmt: skip
    den = None

    # ---- CSMP training
    torch.manual_seed(0)
    csmp = CSMP(cfg.csmp, cfg.csmp_input_dim, cfg.motion_dim).to(dev)
    res["csmp_parameters"] = sum(p.numel() for p in csmp.parameters())
    c_loss = CSMPLoss(csmp).train()
    c_opt = torch.optim.AdamW(csmp.parameters(), lr=cfg.csmp.lr, weight_decay=cfg.csmp.weight_decay)
    cb, ctx = cfg.csmp.batch_size, cfg.csmp.context
    c_batch = (
        torch.randn(cb, ctx, cfg.csmp_input_dim, device=dev),
        torch.randn(cb, ctx, cfg.motion_dim, device=dev),
    )

    def csmp_step():
        with bf16:
            loss = c_loss(*c_batch)
        c_opt.zero_grad(set_to_none=True)
        loss.backward()
        c_opt.step()

    peak_reset()
    t = timed(csmp_step, runs)
    res["csmp_train"] = {"batch": [cb, ctx], "step_s": t, "steps_per_s": 1 / t, "peak_gib": peak_gib()}
    csmp = c_loss = c_opt = None

    # ---- data2vec feature extraction (base architectures, random weights)
    try:
        import transformers

        from embody.gesture.features import AudioFeatures, TextFeatures, Word

        torch.manual_seed(0)
        small = {"hidden_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2, "intermediate_size": 64}
        akw = {**small, "conv_dim": (16,) * 7, "num_conv_pos_embedding_groups": 4} if args.dry_run_cpu else {}
        amodel = transformers.Data2VecAudioModel(transformers.Data2VecAudioConfig(**akw))
        afx = AudioFeatures((amodel, None), device=str(dev))
        audio = torch.randn(60 * 16000).numpy() * 0.1
        ta = timed(lambda: afx(audio), max(1, runs // 3), warmup=1)
        res["data2vec_audio_60s"] = {"wall_s": ta, "rtf": 60 / ta}
        from tokenizers import Tokenizer, models, pre_tokenizers

        vocab = {"<s>": 0, "<pad>": 1, "</s>": 2, "<unk>": 3, "word": 4}
        tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
        tok.pre_tokenizer = pre_tokenizers.Whitespace()
        fast = transformers.PreTrainedTokenizerFast(
            tokenizer_object=tok, cls_token="<s>", sep_token="</s>", pad_token="<pad>", unk_token="<unk>"
        )
        tkw = small if args.dry_run_cpu else {}
        tmodel = transformers.Data2VecTextModel(transformers.Data2VecTextConfig(vocab_size=5, **tkw))
        tfx = TextFeatures((tmodel, fast), device=str(dev))
        words = [Word(i * 0.4, i * 0.4 + 0.3, "word") for i in range(150)]
        tt = timed(lambda: tfx(words, 1800), max(1, runs // 3), warmup=1)
        res["data2vec_text_60s"] = {"wall_s": tt, "rtf": 60 / tt}
    except Exception as exc:  # report, do not hide, a failure of this optional part
        res["data2vec_error"] = f"{type(exc).__name__}: {exc}"

    text = json.dumps(res, indent=2)
    print(text)
    if os.environ.get("OUT"):
        Path(os.environ["OUT"], "gpu_paper_config.json").write_text(text + "\n")
    rows = [
        f"| denoiser training, batch {b} x {w}, bf16 | {res['denoiser_train']['steps_per_s']:.2f} steps/s "
        f"(peak {res['denoiser_train']['peak_gib']:.1f} GiB) |",
        f"| CSMP training, batch {cb} x {ctx}, bf16 | {res['csmp_train']['steps_per_s']:.2f} steps/s "
        f"(peak {res['csmp_train']['peak_gib']:.1f} GiB) |",
    ]
    for s in res["sampling"]:
        rows.append(
            f"| sample {s['seconds']} s, {s['sampler']} {s['steps']} steps, guided | {s['wall_s']:.2f} s = "
            f"RTF {s['rtf']:.1f} (peak {s['peak_gib']:.1f} GiB) |"
        )
    for key in ("data2vec_audio_60s", "data2vec_text_60s"):
        if key in res:
            rows.append(
                f"| {key.replace('_', ' ')} | {res[key]['wall_s']:.2f} s = RTF {res[key]['rtf']:.0f} |"
            )
    body = (
        "## Gesture model, paper configuration on a GPU\n\n"
        f"Device: {res['device']}, torch {res['torch']}. Command: `python -m bench.gpu_paper_config`.\n"
        f"Denoiser {res['denoiser_parameters'] / 1e6:.1f} M, "
        f"CSMP {res['csmp_parameters'] / 1e6:.1f} M parameters.\n\n"
        "| measurement | figure |\n|---|---|\n" + "\n".join(rows) + "\n"
    )
    if args.dry_run_cpu:
        print(body)
        return 0
    try:
        from bench._report import write_section

        write_section("gesture-gpu", body)
    except OSError as exc:
        print(f"could not write docs/BENCHMARKS.md: {exc}", file=sys.stderr)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
