"""The retargeting domain's user-facing error (exit code 2 through the CLI)."""

from __future__ import annotations

from embody.errors import EmbodyError


class RetargetError(EmbodyError, ValueError):
    """A motion, skeleton mapping or robot mapping that cannot be retargeted; the message names it."""
