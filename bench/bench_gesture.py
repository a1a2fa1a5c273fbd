"""Gesture model benchmark on this CPU: training steps/s and sampling real-time factor.

Run from the repository root: ``.venv/bin/python -m bench.bench_gesture``. Uses
``configs/model/cpu_small.yaml`` (the paper's structure at a CPU-sized width) with random data of the
right shapes (the speed of a step does not depend on the values), on one core. Baselines in the same
process: sampling with DDPM over all 100 steps vs DDIM over 20, and guided (2x batch) vs conditional
sampling. One forward pass of the paper configuration (genea2023.yaml) is timed too, to put the GPU
script's figures (bench/gpu_paper_config.py) in proportion.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from bench._report import machine, median_time, write_section  # noqa: E402
from embody.gesture.config import load_config  # noqa: E402
from embody.gesture.csmp import CSMP  # noqa: E402
from embody.gesture.denoiser import Denoiser  # noqa: E402
from embody.gesture.diffusion import GaussianDiffusion, guided  # noqa: E402
from embody.gesture.train import CSMPLoss, DenoiserLoss  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "configs" / "model" / "cpu_small.yaml"
PAPER = REPO / "configs" / "model" / "genea2023.yaml"
SECONDS = 10.0  # length of the sampled clip


def train_step_time(cfg, runs: int = 5) -> tuple[float, float]:
    torch.manual_seed(0)
    d = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    den = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.conditioning_dim, cfg.diffusion.steps)
    loss_mod = DenoiserLoss(den, d).train()
    opt = torch.optim.Adam(den.parameters(), lr=1e-4)
    b, w = cfg.train.batch_size, cfg.train.window
    batch = (
        torch.randn(b, w, cfg.motion_dim),
        torch.randn(b, w, cfg.conditioning_dim),
        torch.randint(0, d.steps, (b,)),
        torch.randn(b, w, cfg.motion_dim),
        torch.rand(b) < 0.1,
    )

    def gesture_step():
        opt.zero_grad()
        loss_mod(*batch).backward()
        torch.nn.utils.clip_grad_norm_(den.parameters(), 25.0)
        opt.step()

    csmp = CSMP(cfg.csmp, cfg.csmp_input_dim, cfg.motion_dim)
    c_loss = CSMPLoss(csmp).train()
    c_opt = torch.optim.AdamW(csmp.parameters(), lr=1e-5)
    cb = 8
    c_batch = (
        torch.randn(cb, cfg.csmp.context, cfg.csmp_input_dim),
        torch.randn(cb, cfg.csmp.context, cfg.motion_dim),
    )

    def csmp_step():
        c_opt.zero_grad()
        c_loss(*c_batch).backward()
        c_opt.step()

    return median_time(gesture_step, runs=runs), median_time(csmp_step, runs=3)


def sample_time(cfg, sampler: str, scale: float, k: int | None = None) -> float:
    torch.manual_seed(0)
    d = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    den = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.conditioning_dim, cfg.diffusion.steps).eval()
    t = int(SECONDS * 30)
    cond = torch.randn(1, t, cfg.conditioning_dim)
    fn = guided(den, cond, scale)
    return median_time(
        lambda: d.sample(fn, (1, t, cfg.motion_dim), torch.Generator().manual_seed(0), sampler=sampler, k=k),
        runs=3,
    )


def paper_forward_time() -> float:
    cfg = load_config(PAPER)
    torch.manual_seed(0)
    den = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.conditioning_dim, cfg.diffusion.steps).eval()
    t = int(SECONDS * 30)
    x, c = torch.randn(2, t, cfg.motion_dim), torch.randn(2, t, cfg.conditioning_dim)
    with torch.no_grad():
        return median_time(lambda: den(x, torch.tensor([50, 50]), c), runs=3)


def main() -> int:
    torch.set_num_threads(1)
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        pinned = "pinned to one core"
    except (AttributeError, OSError):
        pinned = "not pinned"
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    cfg = load_config(SMALL)
    t_train, t_csmp = train_step_time(cfg)
    t_ddpm_g = sample_time(cfg, "ddpm", 1.0)
    t_ddpm_c = sample_time(cfg, "ddpm", 0.0)
    t_ddim_g = sample_time(cfg, "ddim", 1.0, k=20)
    t_paper = paper_forward_time()
    paper_ddpm = t_paper * 100
    from embody.commands.model import model_info

    small = model_info(SMALL)
    paper = model_info(PAPER)
    rows = [
        (f"denoiser training step, batch {cfg.train.batch_size} x {cfg.train.window} frames",
         f"{t_train * 1e3:.0f} ms = **{1 / t_train:.2f} steps/s**"),
        (f"CSMP training step, batch 8 x {cfg.csmp.context} frames",
         f"{t_csmp * 1e3:.0f} ms = {1 / t_csmp:.2f} steps/s"),
        (f"sample {SECONDS:.0f} s, DDPM 100 steps, guided (scale 1)",
         f"{t_ddpm_g:.2f} s = **real-time factor {SECONDS / t_ddpm_g:.2f}**"),
        (f"sample {SECONDS:.0f} s, DDPM 100 steps, conditional only (scale 0)",
         f"{t_ddpm_c:.2f} s = RTF {SECONDS / t_ddpm_c:.2f} (guidance costs x{t_ddpm_g / t_ddpm_c:.2f})"),
        (f"sample {SECONDS:.0f} s, DDIM 20 steps, guided",
         f"{t_ddim_g:.2f} s = **RTF {SECONDS / t_ddim_g:.2f}** (x{t_ddpm_g / t_ddim_g:.1f} vs DDPM)"),
        (f"paper config ({paper['denoiser_parameters'] / 1e6:.1f} M), one guided pass over {SECONDS:.0f} s",
         f"{t_paper:.2f} s (DDPM-100 ~ {paper_ddpm:.0f} s: RTF ~ {SECONDS / paper_ddpm:.3f} on this CPU)"),
    ]  # fmt: skip
    table = "| measurement | figure |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)
    body = f"""## Gesture model (training and sampling on the CPU)

Machine: {machine()}; torch {torch.__version__}, 1 thread, {pinned}; load average at start {load}.
Command: `.venv/bin/python -m bench.bench_gesture` (random data of the real shapes; medians).

Config `configs/model/cpu_small.yaml`: denoiser {small["denoiser_parameters"] / 1e6:.2f} M parameters
({small["residual_blocks"]} x {small["tisa_layers_per_block"]} TISA, {small["residual_channels"]} channels),
CSMP {small["csmp_parameters"] / 1e6:.2f} M, {cfg.diffusion.steps} diffusion steps.

{table}

Real-time factor = seconds of motion produced per second of compute (> 1 is faster than real time).
Targets: none set for CPU training; the paper configuration is meant for a GPU host
(`bench/gpu_paper_config.py` measures it there; not run: no GPU was lent to this task).
"""
    write_section("gesture", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
