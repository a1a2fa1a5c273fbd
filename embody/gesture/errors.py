"""Errors of the gesture model, mapped to exit codes by the CLI (all are bad input: exit 2)."""

from __future__ import annotations

from embody.errors import EmbodyError


class GestureError(EmbodyError, ValueError):
    """Bad input to the gesture model (config, data cache, checkpoint)."""


class FeatureError(GestureError):
    """Speech input (audio or word timings) that cannot be turned into features."""


class ModelNotAvailable(GestureError):
    """A pretrained feature model is neither a local folder nor in the Hugging Face cache."""


class ConfigError(GestureError):
    """A model config that is missing a key or has a value of the wrong kind."""


class CheckpointError(GestureError):
    """A checkpoint that is missing, truncated, or of another kind than expected."""
