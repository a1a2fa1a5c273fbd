"""Where the bundled demo lives: the demo checkpoint, its tiny speech encoders, the demo speech.

Why a module of its own: every command that takes ``--checkpoint`` (generate, perform, serve, demo)
accepts the literal name ``demo`` for the bundled checkpoint, and they must all mean the same file.
Imports nothing heavy (no torch), so robot-side commands can use it.

The demo checkpoint is trained by ``scripts/train_demo_model.sh`` on the project's synthetic co-speech
corpus with random-initialised (never pretrained) data2vec-shaped speech encoders: it shows the
machinery, not human-likeness.
"""

from __future__ import annotations

import os
from pathlib import Path

from embody.errors import EmbodyError

DEMO_NAME = "demo"
ASSETS = Path(__file__).resolve().parents[1] / "assets"
DEMO_MODEL_DIR = ASSETS / "demo_model"
DEMO_CHECKPOINT = DEMO_MODEL_DIR / "gesture.pt"
DEMO_AUDIO_MODEL = DEMO_MODEL_DIR / "audio_encoder"
DEMO_TEXT_MODEL = DEMO_MODEL_DIR / "text_encoder"
DEMO_SPEECH = ASSETS / "demo" / "speech.wav"
DEMO_TRANSCRIPT = ASSETS / "demo" / "speech.tsv"
DEMO_LABEL = (
    "demo model: trained on a synthetic co-speech corpus with random-feature speech encoders; "
    "it shows the machinery, not human-likeness"
)


def is_demo(name_or_path: str | os.PathLike | None) -> bool:
    """True for the literal name ``demo`` (write ``./demo`` for a file of that name)."""
    return name_or_path is not None and str(name_or_path) == DEMO_NAME


def resolve_checkpoint(name_or_path: str | os.PathLike) -> Path:
    """``"demo"`` -> the bundled demo checkpoint; anything else -> that path, unchanged.

    A missing bundled checkpoint (a broken install) is an ``EmbodyError`` naming the file and how to
    rebuild it; a missing user path is left to the checkpoint loader, which names it.
    """
    if is_demo(name_or_path):
        if not DEMO_CHECKPOINT.is_file():
            raise EmbodyError(
                f"{DEMO_CHECKPOINT}: the bundled demo checkpoint is missing; rebuild it with "
                "scripts/train_demo_model.sh"
            )
        return DEMO_CHECKPOINT
    return Path(name_or_path)
