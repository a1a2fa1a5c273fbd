"""Errors of the avatar layer (VRM mapping, VMC target)."""

from __future__ import annotations

from embody.errors import EmbodyError


class AvatarError(EmbodyError, ValueError):
    """A VRM mapping, motion or audio that cannot drive an avatar (exit 2)."""


class AvatarTargetError(EmbodyError, OSError):
    """A VMC target that cannot be used: unresolvable host, bad port, local port in use (exit 2)."""
