"""DDPM with epsilon prediction, a linear beta schedule, classifier-free guidance and a DDIM sampler.

Why these choices: LDA trains with the plain unweighted MSE between the true and predicted noise and
samples with full ancestral DDPM over all N steps; that is the paper's setting and the default. DDIM
(deterministic, k of the N steps) is offered as a faster sampler beyond the paper.

Classifier-free guidance (the paper's, by conditioning dropout). The guided noise is

    eps = eps_cond + scale * (eps_cond - eps_uncond)

so ``scale = 0`` is exactly the conditional model, and scale s equals the common "w = 1 + s" form.
The public LDA code instead mixes separately trained checkpoints at sampling time,
``eps = eps_0 + sum_i g_i (eps_i - eps_0)``; ``mix_experts`` implements that form.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

EpsFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # (x_t, t (B,) long) -> eps_hat


class GaussianDiffusion:
    def __init__(self, steps: int, beta_start: float, beta_end: float):
        self.steps = steps
        betas = torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
        self.betas = betas
        self.alphas = 1.0 - betas
        self.alpha_bar = torch.cumprod(self.alphas, dim=0)
        self.alpha_bar_prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alpha_bar[:-1]])

    def _at(self, table: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return table.to(like.device)[t].to(like.dtype).view(-1, *([1] * (like.dim() - 1)))

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps."""
        ab = self._at(self.alpha_bar, t, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def eps_from_x0(self, x_t: torch.Tensor, t: torch.Tensor, x0_hat: torch.Tensor) -> torch.Tensor:
        """The noise implied by a clean-sample prediction at step t."""
        ab = self._at(self.alpha_bar, t, x_t).float()
        return ((x_t.float() - ab.sqrt() * x0_hat.float()) / (1 - ab).sqrt()).to(x0_hat.dtype)

    def as_eps_model(
        self, model: Callable[..., torch.Tensor], prediction: str
    ) -> Callable[..., torch.Tensor]:
        """``model(x, t, cond, drop)`` whose output is eps, whatever the network predicts."""
        if prediction == "eps":
            return model
        if prediction != "x0":
            raise ValueError(f"prediction must be 'eps' or 'x0', got {prediction!r}")

        def fn(x: torch.Tensor, t: torch.Tensor, cond=None, drop=None) -> torch.Tensor:
            return self.eps_from_x0(x, t, model(x, t, cond, drop))

        return fn

    # ------------------------------------------------------------------------------------ samplers
    @torch.no_grad()
    def sample(
        self,
        eps_fn: EpsFn,
        shape: tuple[int, ...],
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        sampler: str = "ddpm",
        k: int | None = None,
        progress: Callable[[int, int], None] | None = None,
        known: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Draw x_0 from noise. All randomness comes from ``generator`` on the CPU, so a seed gives the
        same sample on any device (up to the device's arithmetic).

        ``known = (x0, mask)``: frames where the (T,) bool ``mask`` is set are pinned to ``x0`` by
        replacement (before every step they are set to ``q_sample(x0, t)``), so the rest is denoised as a
        continuation of them (how ``GestureGenerator.sample_chunks`` joins streamed chunks)."""
        x = torch.randn(shape, generator=generator, device="cpu").to(device)
        if known is not None:
            eps_fn = _pin(self, eps_fn, known, generator)
        if sampler == "ddim":
            return self._ddim(eps_fn, x, k or self.steps, progress)
        for n in reversed(range(self.steps)):
            t = torch.full((shape[0],), n, dtype=torch.long, device=device)
            eps = eps_fn(x, t).to(x.dtype)
            a, ab, beta = self.alphas[n], self.alpha_bar[n], self.betas[n]
            x = (x - float(beta / (1 - ab).sqrt()) * eps) / float(a.sqrt())
            if n > 0:
                var = beta * (1 - self.alpha_bar_prev[n]) / (1 - ab)
                z = torch.randn(shape, generator=generator, device="cpu").to(device)
                x = x + float(var.sqrt()) * z
            if progress:
                progress(self.steps - n, self.steps)
        return x

    def ddim_timesteps(self, k: int) -> list[int]:
        """k training steps spread evenly from 0 to N-1 (both ends included)."""
        if k >= self.steps:
            return list(range(self.steps))
        return sorted({int(round(v)) for v in torch.linspace(0, self.steps - 1, k).tolist()})

    def _ddim(self, eps_fn: EpsFn, x: torch.Tensor, k: int, progress) -> torch.Tensor:
        ts = self.ddim_timesteps(k)
        for i in reversed(range(len(ts))):
            n = ts[i]
            ab = self.alpha_bar[n]
            ab_prev = self.alpha_bar[ts[i - 1]] if i > 0 else torch.tensor(1.0, dtype=torch.float64)
            t = torch.full((x.shape[0],), n, dtype=torch.long, device=x.device)
            eps = eps_fn(x, t).to(x.dtype)
            # x_prev = sqrt(ab_prev) x0_hat + sqrt(1 - ab_prev) eps, written without dividing by the
            # tiny sqrt(ab) of the noisiest steps in float32
            c_x = (ab_prev / ab).sqrt()
            c_eps = (1 - ab_prev).sqrt() - (ab_prev * (1 - ab) / ab).sqrt()
            x = float(c_x) * x + float(c_eps) * eps
            if progress:
                progress(len(ts) - i, len(ts))
        return x


def _pin(diffusion: GaussianDiffusion, eps_fn: EpsFn, known, generator: torch.Generator) -> EpsFn:
    """eps_fn that first overwrites the known frames of x_t (in place, so the sampler's update uses
    them too) with a fresh forward-noised copy of their clean values at step t."""
    x0, mask = known

    def fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        noise = torch.randn(x0.shape, generator=generator, device="cpu").to(x.device, x.dtype)
        x[:, mask] = diffusion.q_sample(x0.to(x.device, x.dtype), t, noise)[:, mask]
        return eps_fn(x, t)

    return fn


def clip_denoised(diffusion: GaussianDiffusion, eps_fn: EpsFn, limit: float) -> EpsFn:
    """eps_fn whose implied clean sample ``x0_hat = (x_t - sqrt(1 - abar) eps) / sqrt(abar)`` is clipped
    to [-limit, limit] (standardised units), the eps recomputed from it.

    Why: with large betas (LDA's 0.0074 -> 0.78 over 100 steps, abar_N ~ 1e-22) every DDPM step divides
    by sqrt(alpha) ~ 0.47, so a model that under-predicts the noise (any model early in training)
    makes samples grow without bound. Clipping x0_hat is the usual DDPM guard; it changes nothing for a
    model whose predictions stay inside the data's range. Works for both samplers, since both are
    functions of (x_t, eps). ``limit <= 0`` returns ``eps_fn`` unchanged (the paper's sampler).
    """
    if limit <= 0:
        return eps_fn

    def fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        eps = eps_fn(x, t)
        ab = diffusion._at(diffusion.alpha_bar, t, x).float()
        xf = x.float()
        x0 = ((xf - (1 - ab).sqrt() * eps.float()) / ab.sqrt()).clamp(-limit, limit)
        return ((xf - ab.sqrt() * x0) / (1 - ab).sqrt()).to(eps.dtype)

    return fn


def guided(model: Callable[..., torch.Tensor], cond: torch.Tensor | None, scale: float) -> EpsFn:
    """eps_fn for ``model(x, t, cond, drop)`` with classifier-free guidance of the given scale.

    scale 0 (or no conditioning) is the conditional model alone; otherwise the conditional and the
    null-conditioned predictions come from one batched forward pass.
    """
    if cond is None or scale == 0:
        return lambda x, t: model(x, t, cond, None)

    def eps_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        drop = torch.cat([torch.zeros(b, dtype=torch.bool), torch.ones(b, dtype=torch.bool)]).to(x.device)
        both = model(torch.cat([x, x]), torch.cat([t, t]), torch.cat([cond, cond]), drop)
        eps_c, eps_u = both[:b], both[b:]
        return eps_c + scale * (eps_c - eps_u)

    return eps_fn


def mix_experts(base: EpsFn, experts: list[EpsFn], weights: list[float]) -> EpsFn:
    """The public LDA code's guidance: eps = eps_0 + sum_i g_i (eps_i - eps_0) over separate models."""

    def eps_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        e0 = base(x, t)
        return e0 + sum(g * (e(x, t) - e0) for e, g in zip(experts, weights, strict=True))

    return eps_fn


def chunked(model: Callable[..., torch.Tensor], chunk: int, overlap: int) -> Callable[..., torch.Tensor]:
    """``model(x, t, cond, drop)`` evaluated on overlapping time chunks of (B, T, *) and cross-faded.

    Why: TISA attention is O(T^2) in memory; its fixed decay makes each layer local, so a noise
    prediction from a chunk with ``overlap`` frames of context on each side matches the full pass in
    the chunk's interior, and the linear cross-fade over the overlap leaves no seam.
    """
    if chunk <= 0:
        return model

    def fn(x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None, drop=None) -> torch.Tensor:
        total = x.shape[1]
        if total <= chunk:
            return model(x, t, cond, drop)
        step = chunk - overlap
        starts = list(range(0, total - chunk + 1, step))
        if starts[-1] + chunk < total:
            starts.append(total - chunk)
        out = torch.zeros_like(x)
        norm = torch.zeros(total, device=x.device, dtype=x.dtype)
        # in each overlap, the outer quarter of a chunk is context only (weight 0: edge effects live
        # there), the middle half cross-fades with a raised cosine, the inner quarter has weight 1
        i = torch.arange(overlap, device=x.device, dtype=x.dtype)
        edge = torch.clamp((i + 0.5 - overlap / 4) / (overlap / 2), 0, 1) if overlap > 0 else i
        edge = torch.sin(edge * torch.pi / 2) ** 2
        for s in starts:
            w = torch.ones(chunk, device=x.device, dtype=x.dtype)
            if overlap > 0:
                if s > 0:
                    w[:overlap] = edge
                if s + chunk < total:
                    w[-overlap:] = edge.flip(0)
            c = cond[:, s : s + chunk] if cond is not None else None
            out[:, s : s + chunk] += w[None, :, None] * model(x[:, s : s + chunk], t, c, drop)
            norm[s : s + chunk] += w
        return out / norm[None, :, None]

    return fn
