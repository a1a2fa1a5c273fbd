"""The denoiser's conditioning: CSMP over both agents' speech, per frame (T, 2 * embed_dim).

Why a module of its own: this is model code that training (to build the conditioning cache and the
validation set) and inference (``GestureGenerator``) both run, so it lives beside ``csmp.py`` and
serving a model never loads the trainer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from embody.gesture.checkpoint import Normaliser
from embody.gesture.config import config_from_dict
from embody.gesture.csmp import CSMP, combine_speech
from embody.gesture.dataset import Take


def load_csmp(ckpt: dict[str, Any], device: torch.device | str = "cpu") -> tuple[CSMP, dict[str, Normaliser]]:
    """The frozen CSMP of a checkpoint dict (kind csmp, or the one a gesture checkpoint embeds)."""
    cfg = config_from_dict(ckpt["config"], "csmp checkpoint")
    model = CSMP(cfg.csmp, cfg.csmp_input_dim, cfg.motion_dim)
    model.load_state_dict(ckpt["model"])
    model.to(device).eval()
    return model, {k: Normaliser.from_dict(v) for k, v in ckpt["normalisers"].items()}


def agent_speech(take: Take, agent: str, mode: str) -> np.ndarray:
    """One agent's combined CSMP input (text and audio data2vec, ``mode`` concat | sum) of a cached take."""
    if agent == "main":
        return combine_speech(take.speaker_audio, take.speaker_text, mode)
    return combine_speech(take.interlocutor_audio, take.interlocutor_text, mode)


def speech_conditioning(
    csmp: CSMP, norms: dict[str, Normaliser], main: np.ndarray, interlocutor: np.ndarray, device
) -> np.ndarray:
    """(T, speech_dim) x 2 combined speech features -> (T, 2 * embed_dim) CSMP conditioning."""
    parts = []
    for s in (main, interlocutor):
        x = torch.from_numpy(norms["speech"].encode(s)).to(device)
        parts.append(csmp.embed_speech(x).cpu().numpy())
    return np.concatenate(parts, axis=1).astype(np.float32)


def take_conditioning(csmp: CSMP, norms: dict[str, Normaliser], take: Take, mode: str, device) -> np.ndarray:
    """The conditioning of a cached take (main agent and interlocutor)."""
    main, other = agent_speech(take, "main", mode), agent_speech(take, "interlocutor", mode)
    return speech_conditioning(csmp, norms, main, other, device)
