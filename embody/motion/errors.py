"""The one error type of the motion layer."""

from __future__ import annotations

from embody.errors import EmbodyError


class MotionFormatError(EmbodyError, ValueError):
    """A motion file or array that cannot be used (exit 2).

    The message is one line naming the file, the line or frame (and joint where it helps) and what
    was expected, so a user can find and fix the problem without a traceback.
    """
