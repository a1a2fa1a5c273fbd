"""Training of CSMP and of the gesture denoiser: one readable loop, CPU, one GPU or DDP via torchrun.

Why one loop: both models are "sample a batch of windows, compute a loss, step Adam(W) with warm-up,
decay and gradient clipping, log, checkpoint". Distributed training is switched on by the environment
``torchrun`` sets (WORLD_SIZE > 1), not by a separate code path; each rank draws its own batches from
its own seeded generator. On a GPU the forward pass runs under bf16 autocast.

Outputs in OUT: ``csmp.pt`` / ``gesture.pt`` (see checkpoint.py), ``csmp-loss.jsonl`` /
``gesture-loss.jsonl`` (one JSON line per ``log_every`` steps: step, loss, lr, seconds).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from embody.gesture.checkpoint import Normaliser, for_inference, load_checkpoint, save_checkpoint
from embody.gesture.conditioning import agent_speech, load_csmp, take_conditioning
from embody.gesture.config import ModelConfig, config_from_dict, load_config
from embody.gesture.csmp import CSMP, combine_speech
from embody.gesture.dataset import CacheMeta, Take, crop, iter_cache, load_cache, sliding_windows
from embody.gesture.denoiser import Denoiser
from embody.gesture.diffusion import GaussianDiffusion
from embody.gesture.errors import GestureError


# ------------------------------------------------------------------------------------------ runtime
@dataclass
class Runtime:
    rank: int = 0
    world: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def autocast(self):
        if self.device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()


def setup_runtime(device: str | None = None) -> Runtime:
    """Single process unless torchrun's WORLD_SIZE > 1; then one process group, one GPU per rank."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        import torch.distributed as dist

        cuda = torch.cuda.is_available() and device != "cpu"
        if not dist.is_initialized():
            dist.init_process_group("nccl" if cuda else "gloo")
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if cuda:
            torch.cuda.set_device(local)
        dev = torch.device(f"cuda:{local}" if cuda else "cpu")
        return Runtime(dist.get_rank(), world, dev)
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    return Runtime(0, 1, dev)


def lr_lambda(warmup: int, gamma: float, every: int) -> Callable[[int], float]:
    """Linear warm-up over ``warmup`` steps, then x``gamma`` every ``every`` steps (LDA's StepLR)."""

    def f(step: int) -> float:
        w = min(1.0, (step + 1) / warmup) if warmup > 0 else 1.0
        return w * gamma ** (step // max(1, every))

    return f


def lr_plan(cfg: ModelConfig, kind: str, max_steps: int | None = None) -> dict[str, Any]:
    """What a training run of ``kind`` (csmp | gesture) would do: steps and the learning rate at the
    first and the last optimiser step, from the same ``lr_lambda`` the optimiser uses."""
    if kind == "csmp":
        base, warmup, gamma, every, total = cfg.csmp.lr, cfg.csmp.warmup_steps, 1.0, 1, cfg.csmp.max_steps
    else:
        t = cfg.train
        base, warmup, gamma, every, total = t.lr, t.warmup_steps, t.decay_gamma, t.decay_every, t.max_steps
    total = max_steps if max_steps is not None else total
    f = lr_lambda(warmup, gamma, every)
    return {
        "kind": kind,
        "max_steps": total,
        "lr": base,
        "warmup_steps": warmup,
        "lr_first_step": base * f(0),
        "lr_last_step": base * f(total - 1),
        "last_to_base": f(total - 1),
    }


# ------------------------------------------------------------------------------------- loss modules
class CSMPLoss(nn.Module):
    def __init__(self, csmp: CSMP):
        super().__init__()
        self.csmp = csmp

    def forward(self, speech: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        return self.csmp.loss(speech, motion)


class DenoiserLoss(nn.Module):
    """L_simple for the batch (the MSE to the noise, or to the clean motion for an x0 model); t, noise
    and the guidance drop mask are drawn outside (seeded)."""

    def __init__(
        self, denoiser: Denoiser, diffusion: GaussianDiffusion, prediction: str = "eps", velocity: float = 0.0
    ):
        super().__init__()
        self.denoiser = denoiser
        self.diffusion = diffusion
        self.prediction = prediction
        self.velocity = velocity  # x0 models: weight of the frame-difference (velocity) term

    def forward(self, x0, cond, t, noise, drop) -> torch.Tensor:
        out = self.denoiser(self.diffusion.q_sample(x0, t, noise), t, cond, drop).float()
        target = (x0 if self.prediction == "x0" else noise).float()
        loss = torch.mean((out - target) ** 2)
        if self.velocity > 0:
            loss = loss + self.velocity * torch.mean((out.diff(dim=1) - target.diff(dim=1)) ** 2)
        return loss


# ------------------------------------------------------------------------------------------ the loop
def _fit(
    loss_module: nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    batch_fn: Callable[[], tuple],
    *,
    rt: Runtime,
    step0: int,
    max_steps: int,
    grad_clip: float,
    log_every: int,
    save_every: int,
    save: Callable[[int], None],
    log_path: Path,
    progress: bool,
    label: str,
    validate: Callable[[], float] | None = None,
    on_best: Callable[[], None] | None = None,
) -> list[float]:
    from tqdm import tqdm

    model: nn.Module = loss_module
    if rt.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        ids = [rt.device.index] if rt.device.type == "cuda" else None
        model = DistributedDataParallel(loss_module, device_ids=ids)
    model.train()
    losses: list[float] = []
    bar = tqdm(total=max_steps, initial=step0, desc=label, disable=not (progress and rt.main), unit="step")
    t0, window, best = time.perf_counter(), [], math.inf
    with open(log_path, "a") if rt.main else contextlib.nullcontext() as log:
        for step in range(step0, max_steps):
            batch = batch_fn()
            with rt.autocast():
                loss = model(*batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), grad_clip)
            optimizer.step()
            scheduler.step()
            value = float(loss.detach())
            if not math.isfinite(value):
                raise GestureError(
                    f"{label}: loss became {value} at step {step + 1}; lower the learning rate"
                )
            losses.append(value)
            window.append(value)
            bar.update(1)
            done = step + 1
            if done % log_every == 0 or done == max_steps:
                mean = float(np.mean(window))
                window = []
                bar.set_postfix(loss=f"{mean:.4f}")
                if log is not None:
                    rec = {"step": done, "loss": mean, "lr": scheduler.get_last_lr()[0]}
                    rec["seconds"] = round(time.perf_counter() - t0, 3)
                    log.write(json.dumps(rec) + "\n")
                    log.flush()
            if rt.main and (done % save_every == 0 or done == max_steps):
                save(done)
                if validate is not None:
                    loss_module.eval()
                    with torch.no_grad(), rt.autocast():
                        val = float(validate())
                    loss_module.train()
                    if log is not None:
                        log.write(json.dumps({"step": done, "val_loss": val}) + "\n")
                        log.flush()
                    if val < best and on_best is not None:
                        on_best()
                    best = min(best, val)
    bar.close()
    return losses


def _resolve(config: ModelConfig | str | os.PathLike) -> ModelConfig:
    return config if isinstance(config, ModelConfig) else load_config(config)


def _set_motion_dim(cfg: ModelConfig, meta: CacheMeta) -> ModelConfig:
    d = cfg.to_dict()
    d["motion_dim"] = meta.motion_dim
    if meta.feature_dim != cfg.features.dim:
        raise GestureError(
            f"data cache features are {meta.feature_dim}-d, the config's features.dim is {cfg.features.dim}"
        )
    return config_from_dict(d, cfg.name)


def _meta_fields(meta: CacheMeta, cfg: ModelConfig) -> dict[str, Any]:
    return {
        "skeleton_bvh": meta.skeleton_bvh,
        "motion_features": meta.motion_features,
        "features": {
            "audio_model": meta.audio_model or cfg.features.audio_model,
            "text_model": meta.text_model or cfg.features.text_model,
            "dim": cfg.features.dim,
            "fps": meta.fps,
        },
    }


def _generator_state(g: np.random.Generator) -> dict:
    return g.bit_generator.state


def _restore(ckpt: dict[str, Any] | None, model: nn.Module, opt, sched, rng: np.random.Generator) -> int:
    """Resume: weights, optimiser, scheduler and batch sampler from ``ckpt``; the step to go on from
    (0 without a checkpoint)."""
    if ckpt is None:
        return 0
    model.load_state_dict(ckpt["model"])
    opt.load_state_dict(ckpt["train_state"]["optimizer"])
    sched.load_state_dict(ckpt["train_state"]["scheduler"])
    rng.bit_generator.state = ckpt["train_state"]["generator"]
    return int(ckpt["step"])


# --------------------------------------------------------------------------------------------- CSMP
def _csmp_pairs(takes: list[Take], agents: list[str]) -> list[tuple[str, int, np.ndarray]]:
    """(agent, take index, motion) with mocap: the main agent, and the interlocutor when cached."""
    pairs = []
    for i, tk in enumerate(takes):
        if "main" in agents and tk.motion is not None:
            pairs.append(("main", i, tk.motion))
        if "interlocutor" in agents and tk.interlocutor_motion is not None:
            pairs.append(("interlocutor", i, tk.interlocutor_motion))
    return pairs


def _csmp_speech_window(takes, pairs, k: int, start: int, norm: Normaliser, c) -> np.ndarray:
    """Standardised combined speech of pair k, frames [start, start + context), zero-padded."""
    agent, i, _ = pairs[k]
    tk = takes[i]
    a = tk.speaker_audio if agent == "main" else tk.interlocutor_audio
    t = tk.speaker_text if agent == "main" else tk.interlocutor_text
    x = norm.encode(combine_speech(a[start : start + c.context], t[start : start + c.context], c.combine))
    return crop(x, 0, c.context)


def _has_split(data_dir: str | os.PathLike, split: str) -> bool:
    folder = Path(data_dir) / split
    return folder.is_dir() and any(folder.glob("*.npz"))


def _checkpoint(kind: str, cfg: ModelConfig, model: nn.Module, norms: dict, opt, sched, rng,
                meta: CacheMeta, step: int, **extra: Any) -> dict[str, Any]:
    """The checkpoint dict (format in embody.gesture.checkpoint) of a CSMP or denoiser being trained."""
    return {
        "kind": kind,
        "config": cfg.to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "normalisers": {k: v.to_dict() for k, v in norms.items()},
        **extra,
        "step": step,
        "train_state": {
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "generator": _generator_state(rng),
        },
        **_meta_fields(meta, cfg),
    }


def train_csmp(
    config: ModelConfig | str | os.PathLike,
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    max_steps: int | None = None,
    resume: bool = False,
    device: str | None = None,
    progress: bool = True,
) -> Path:
    """Contrastive pre-training on sliding windows of both agents; writes OUT/csmp.pt."""
    rt = setup_runtime(device)
    # speech in float16: the windows are combined and standardised per batch, so the cache is held
    # once, at half size (mirrored takes share their twin's speech)
    meta, takes = load_cache(data_dir, "trn", speech_dtype=np.float16)
    cfg = _set_motion_dim(_resolve(config), meta)
    c = cfg.csmp
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "csmp.pt"
    pairs = _csmp_pairs(takes, c.agents)
    ckpt = load_checkpoint(path, "csmp") if resume and path.exists() else None
    if ckpt is not None:
        norms = {k: Normaliser.from_dict(v) for k, v in ckpt["normalisers"].items()}
    else:
        speech_rows = (agent_speech(takes[i], agent, c.combine) for agent, i, _ in pairs)
        norms = {"speech": Normaliser.fit(speech_rows), "motion": Normaliser.fit(m for _, _, m in pairs)}
    motion = [norms["motion"].encode(m) for _, _, m in pairs]

    def speech_window(k: int, start: int) -> np.ndarray:
        return _csmp_speech_window(takes, pairs, k, start, norms["speech"], c)

    windows = [(k, s) for k, m in enumerate(motion) for s in sliding_windows(len(m), c.context, c.train_hop)]
    if len(windows) < 2:
        raise GestureError(
            f"{data_dir}: {len(windows)} CSMP window(s); the contrastive loss needs at least 2"
        )
    batch_size = min(c.batch_size, len(windows))

    torch.manual_seed(cfg.train.seed)
    model = CSMP(c, cfg.csmp_input_dim, cfg.motion_dim).to(rt.device)
    opt = torch.optim.AdamW(model.parameters(), lr=c.lr, weight_decay=c.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(c.warmup_steps, 1.0, 1))
    rng = np.random.default_rng(cfg.train.seed + rt.rank)
    step0 = _restore(ckpt, model, opt, sched, rng)
    order: list[int] = []

    def batch_fn():
        nonlocal order
        idx = []
        while len(idx) < batch_size:
            if not order:
                order = rng.permutation(len(windows)).tolist()
            idx.append(order.pop())
        sp = np.stack([speech_window(*windows[i]) for i in idx])
        mo = np.stack([crop(motion[windows[i][0]], windows[i][1], c.context) for i in idx])
        return torch.from_numpy(sp).to(rt.device), torch.from_numpy(mo).to(rt.device)

    def save(step: int) -> None:
        save_checkpoint(_checkpoint("csmp", cfg, model, norms, opt, sched, rng, meta, step), path)

    validate = _csmp_validation(data_dir, model, norms, c, batch_size, rt.device)
    total = max_steps if max_steps is not None else c.max_steps
    if step0 >= total:
        return path
    _fit(
        CSMPLoss(model), opt, sched, batch_fn, rt=rt, step0=step0, max_steps=total, grad_clip=c.grad_clip,
        log_every=cfg.train.log_every, save_every=cfg.train.save_every, save=save,
        log_path=out / "csmp-loss.jsonl", progress=progress, label="csmp",
        validate=validate, on_best=lambda: shutil.copyfile(path, out / "csmp-best.pt"),
    )  # fmt: skip
    return path


def _csmp_validation(data_dir, model: CSMP, norms: dict[str, Normaliser], c, batch_size: int, device):
    """The contrastive loss over non-overlapping windows of the val split, as a function; None when the
    cache has no val split or fewer than two val windows."""
    if not _has_split(data_dir, "val"):
        return None
    _, vtakes = load_cache(data_dir, "val", need_motion=False, speech_dtype=np.float16)
    vpairs = _csmp_pairs(vtakes, c.agents)
    vmotion = [norms["motion"].encode(m) for _, _, m in vpairs]
    vwin = [(k, s) for k, m in enumerate(vmotion) for s in sliding_windows(len(m), c.context, c.context)]
    groups = [vwin[i : i + batch_size] for i in range(0, len(vwin), batch_size)]
    groups = [g for g in groups if len(g) >= 2]  # the contrastive loss needs two windows
    if not groups:
        return None

    def validate() -> float:
        losses = []
        for g in groups:
            sp = np.stack([_csmp_speech_window(vtakes, vpairs, k, s, norms["speech"], c) for k, s in g])
            mo = np.stack([crop(vmotion[k], s, c.context) for k, s in g])
            losses.append(float(model.loss(torch.from_numpy(sp).to(device), torch.from_numpy(mo).to(device))))
        return float(np.mean(losses))

    return validate


# ------------------------------------------------------------------------------------------ gesture
def train_gesture(
    config: ModelConfig | str | os.PathLike,
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    csmp_checkpoint: str | os.PathLike | None = None,
    max_steps: int | None = None,
    resume: bool = False,
    device: str | None = None,
    progress: bool = True,
) -> Path:
    """Train the denoiser on 150-frame windows conditioned on frozen CSMP embeddings; OUT/gesture.pt."""
    rt = setup_runtime(device)
    meta, takes = iter_cache(data_dir, "trn")  # one take at a time: only motion + conditioning are kept
    cfg = _set_motion_dim(_resolve(config), meta)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "gesture.pt"
    ckpt = load_checkpoint(path, "gesture") if resume and path.exists() else None
    csmp_ckpt = ckpt["csmp"] if ckpt is not None else None
    if csmp_ckpt is None:
        csmp_path = Path(csmp_checkpoint) if csmp_checkpoint else out / "csmp.pt"
        if not csmp_path.is_file():
            raise GestureError(
                f"{csmp_path}: no CSMP checkpoint; run `embody train csmp` first or pass --csmp CKPT"
            )
        csmp_ckpt = for_inference(load_checkpoint(csmp_path, "csmp"))
    csmp, csmp_norms = load_csmp(csmp_ckpt, rt.device)
    if csmp_ckpt["config"]["motion_dim"] != cfg.motion_dim:
        raise GestureError(
            f"CSMP checkpoint has motion_dim {csmp_ckpt['config']['motion_dim']}, the data {cfg.motion_dim}"
        )
    mode = csmp_ckpt["config"]["csmp"]["combine"]
    window = cfg.train.window

    def conditioning(tk: Take) -> np.ndarray:
        return take_conditioning(csmp, csmp_norms, tk, mode, rt.device)

    conds, motions = _conditioning_cache(takes, window, conditioning)
    if not motions:
        raise GestureError(f"{data_dir}: no take has the {window} frames of one training window")
    if ckpt is not None:
        norms = {k: Normaliser.from_dict(v) for k, v in ckpt["normalisers"].items()}
    else:
        norms = {"cond": Normaliser.fit(conds), "motion": Normaliser.fit(motions)}
    encoded: dict[int, np.ndarray] = {}  # standardise each distinct array once, keep sharing it
    for x in conds:
        if id(x) not in encoded:
            encoded[id(x)] = norms["cond"].encode(x)
    conds = [encoded[id(x)] for x in conds]
    motions = [norms["motion"].encode(x) for x in motions]
    counts = np.array([len(m) - window + 1 for m in motions], dtype=np.float64)
    weights = counts / counts.sum()  # every frame starts a window, as LDA's stride-1 unfolding

    torch.manual_seed(cfg.train.seed)
    diffusion = GaussianDiffusion(cfg.diffusion.steps, cfg.diffusion.beta_start, cfg.diffusion.beta_end)
    model = Denoiser(cfg.denoiser, cfg.motion_dim, cfg.denoiser_cond_dim, cfg.diffusion.steps).to(rt.device)
    t = cfg.train
    opt = torch.optim.Adam(model.parameters(), lr=t.lr, betas=(0.9, 0.999), eps=1e-8)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(t.warmup_steps, t.decay_gamma, t.decay_every))
    rng = np.random.default_rng(t.seed + rt.rank)
    step0 = _restore(ckpt, model, opt, sched, rng)
    p_uncond = cfg.diffusion.p_uncond if cfg.diffusion.guidance == "dropout" else 0.0

    # the embody.motion feature layout ends with [root height, dX, dZ, dYaw]: the per-frame deltas
    deltas = np.arange(cfg.motion_dim - 3, cfg.motion_dim) if meta.motion_features.get("joints") else None

    def batch_fn():
        ks = rng.choice(len(motions), size=t.batch_size, p=weights)
        xs, cs = [], []
        for k in ks:
            f = 1.0
            if t.time_stretch_p > 0 and rng.random() < t.time_stretch_p:
                f = 1.0 + float(rng.uniform(-t.time_stretch_range, t.time_stretch_range))
            x, c = stretched_window(motions[k], conds[k], window, f, rng, deltas, norms["motion"])
            xs.append(x)
            cs.append(c)
        x0, c = np.stack(xs), np.stack(cs)
        steps = rng.integers(0, diffusion.steps, size=t.batch_size)
        noise = rng.standard_normal(x0.shape).astype(np.float32)
        drop = rng.random(t.batch_size) < p_uncond
        dev = rt.device
        return (
            torch.from_numpy(x0).to(dev),
            torch.from_numpy(c).to(dev),
            torch.from_numpy(steps).to(dev),
            torch.from_numpy(noise).to(dev),
            torch.from_numpy(drop).to(dev),
        )

    def save(step: int) -> None:
        ckpt = _checkpoint("gesture", cfg, model, norms, opt, sched, rng, meta, step, csmp=csmp_ckpt)
        save_checkpoint(ckpt, path)

    loss_module = DenoiserLoss(model, diffusion, cfg.diffusion.prediction, t.velocity_loss_weight)
    validate = None
    val = _gesture_val_set(data_dir, window, conditioning, norms, diffusion.steps, t)
    if val is not None:
        vx, vc, vt, vn = val

        def validate() -> float:
            total, n = 0.0, 0
            for i in range(0, len(vx), t.batch_size):
                sl = slice(i, i + t.batch_size)
                b = len(vx[sl])
                args = [torch.from_numpy(a[sl]).to(rt.device) for a in (vx, vc, vt, vn)]
                drop = torch.zeros(b, dtype=torch.bool, device=rt.device)
                total += float(loss_module(*args, drop)) * b
                n += b
            return total / n

    total = max_steps if max_steps is not None else t.max_steps
    if step0 >= total:
        return path
    _fit(
        loss_module, opt, sched, batch_fn, rt=rt, step0=step0, max_steps=total,
        grad_clip=t.grad_clip, log_every=t.log_every, save_every=t.save_every, save=save,
        log_path=out / "gesture-loss.jsonl", progress=progress, label="gesture",
        validate=validate, on_best=lambda: shutil.copyfile(path, out / "gesture-best.pt"),
    )  # fmt: skip
    return path


def _conditioning_cache(
    takes, window: int, conditioning: Callable[[Take], np.ndarray]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(conditioning, motion) of every take with at least one ``window``; takes with the same speech
    (a take and its mirror) share one conditioning array, computed once."""
    conds, motions = [], []
    seen: dict[bytes, np.ndarray] = {}  # speech digest -> conditioning
    for tk in takes:
        if tk.n_frames < window:
            continue
        digest = hashlib.sha1()
        for k in ("speaker_audio", "speaker_text", "interlocutor_audio", "interlocutor_text"):
            digest.update(np.ascontiguousarray(getattr(tk, k)).tobytes())
        key = digest.digest()
        if key not in seen:
            seen[key] = conditioning(tk)
        conds.append(seen[key])
        motions.append(tk.motion)
    return conds, motions


def _gesture_val_set(data_dir, window: int, conditioning, norms: dict[str, Normaliser], steps: int, t):
    """A fixed validation batch, so val_loss is comparable across saves: at most ``t.val_windows``
    non-overlapping windows of the val split, spread over all noise levels, noise drawn with
    ``t.val_seed``; (motion, conditioning, steps, noise) arrays, or None without val windows."""
    if not _has_split(data_dir, "val"):
        return None
    vx, vc = [], []
    _, vtakes = iter_cache(data_dir, "val", need_motion=False)
    for tk in vtakes:
        if tk.motion is None or tk.n_frames < window:
            continue
        cond = norms["cond"].encode(conditioning(tk))
        mot = norms["motion"].encode(tk.motion)
        for s0 in range(0, tk.n_frames - window + 1, window):
            vx.append(mot[s0 : s0 + window])
            vc.append(cond[s0 : s0 + window])
    if not vx:
        return None
    pick = np.linspace(0, len(vx) - 1, min(len(vx), t.val_windows)).round().astype(int)
    x, c = np.stack([vx[i] for i in pick]), np.stack([vc[i] for i in pick])
    vt = (np.arange(len(x)) * steps // len(x)).astype(np.int64)  # all noise levels
    vn = np.random.default_rng(t.val_seed).standard_normal(x.shape).astype(np.float32)
    return x, c, vt, vn


def stretched_window(
    motion: np.ndarray,
    cond: np.ndarray,
    window: int,
    factor: float,
    rng: np.random.Generator,
    deltas: np.ndarray | None = None,
    norm: Normaliser | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A random ``window``-frame training pair cut from ``factor`` x window source frames, resampled.

    ``factor`` > 1 squeezes more source into the window (faster motion), so the per-frame root deltas
    (standardised columns ``deltas`` of ``norm``) are scaled by the same ratio in physical units.
    """
    src = int(round(window * factor))
    if src < 2 or src > len(motion):
        src = window
    start = int(rng.integers(0, len(motion) - src + 1))
    if src == window:
        return motion[start : start + window], cond[start : start + window]
    pos = start + np.arange(window) * (src - 1) / (window - 1)
    lo = np.floor(pos).astype(int)
    hi = np.minimum(lo + 1, len(motion) - 1)
    w = (pos - lo)[:, None].astype(np.float32)
    x = (motion[lo] * (1 - w) + motion[hi] * w).astype(np.float32)
    c = (cond[lo] * (1 - w) + cond[hi] * w).astype(np.float32)
    if deltas is not None and norm is not None:
        ratio = (src - 1) / (window - 1)
        mean, std = norm.mean[deltas], norm.std[deltas]
        x[:, deltas] = x[:, deltas] * ratio + mean * (ratio - 1) / std
    return x, c


def read_loss_log(path: str | os.PathLike) -> list[dict[str, float]]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
