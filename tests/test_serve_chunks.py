"""``GestureGenerator.sample_chunks`` (the streaming endpoint's sampler) against an oracle denoiser.

The oracle knows the clean motion x0*(frame) (it reads the frame index from the conditioning) and
returns the exact noise of x_t with respect to it, so any correct sampler ends at x0* exactly. Every
window's offset, the pinned overlap and the cross-fade are then checked to the last frame: the chunks
concatenate to x0* itself, seams included."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

from serve_toy import cached_checkpoint  # noqa: E402

from embody.gesture.errors import GestureError  # noqa: E402
from embody.gesture.features import SpeechFeatures  # noqa: E402


def target(frames: torch.Tensor, dim: int) -> torch.Tensor:
    """A smooth clean motion in the model's (standardised) space: (..., T) -> (..., T, dim)."""
    k = torch.arange(dim, dtype=torch.float32)
    return torch.sin(frames[..., None] / 9.0 + k) * (1 + k / dim)


class Oracle(torch.nn.Module):
    def __init__(self, diffusion, dim):
        super().__init__()
        self.diffusion, self.dim = diffusion, dim

    def forward(self, x, t, cond, drop=None):
        x0 = target(cond[..., 0], self.dim)
        ab = self.diffusion.alpha_bar.to(x.dtype)[t].view(-1, 1, 1)
        return (x - ab.sqrt() * x0) / (1 - ab).sqrt()


@pytest.fixture(scope="module")
def gen(tmp_path_factory):
    from embody.gesture.generate import GestureGenerator

    paths = cached_checkpoint(tmp_path_factory)
    g = GestureGenerator(paths["checkpoint"], "cpu", str(paths["audio_model"]), str(paths["text_model"]))
    g.model = Oracle(g.diffusion, g.cfg.motion_dim)

    def frame_index(main, other):
        idx = torch.arange(main.n_frames, dtype=torch.float32).view(1, -1, 1)
        return idx.repeat(1, 1, g.cfg.denoiser_cond_dim)

    g.conditioning = frame_index
    return g


def speech(n: int) -> SpeechFeatures:
    return SpeechFeatures(np.zeros((n, 32), np.float32), np.zeros((n, 32), np.float32))


CASES = [(100, 30, 8), (61, 30, 8), (30, 30, 8), (17, 30, 8), (75, 25, 0)]


@pytest.mark.parametrize("n, chunk, overlap", CASES)
@pytest.mark.parametrize("sampler", ["ddim", "ddpm"])
def test_chunks_concatenate_to_the_exact_motion(gen, n, chunk, overlap, sampler):
    chunks = list(gen.sample_chunks(speech(n), speech(n), chunk, overlap, sampler=sampler, steps=4,
                                    guidance_scale=0.0))
    whole = np.concatenate(chunks)
    clean = target(torch.arange(n, dtype=torch.float32), gen.cfg.motion_dim)
    expect = gen.norms["motion"].decode(clean.numpy())
    assert whole.shape == expect.shape
    assert np.allclose(whole, expect, atol=2e-3 * np.abs(expect).max())
    if n > chunk:
        assert len(chunks) >= 2 and all(len(c) > 0 for c in chunks)
        assert len(chunks[0]) == chunk - overlap  # the overlap is held back until the next window exists


def test_chunk_settings_are_checked(gen):
    with pytest.raises(GestureError, match="need 0 <= overlap < chunk frames / 2"):
        next(gen.sample_chunks(speech(50), speech(50), 20, 10))
