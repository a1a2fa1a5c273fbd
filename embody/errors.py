"""User-facing errors and their exit codes.

A leaf module: every layer (motion, robot, retarget, sim, servo, gesture) may import it, and it imports
nothing of the project. The CLI turns any ``EmbodyError`` into one ``error: ...`` line on stderr and the
error's ``exit_code``, never a traceback.
"""

from __future__ import annotations


class EmbodyError(Exception):
    """Bad input or usage: exit code 2. The message names the file, frame, joint or servo."""

    exit_code: int = 2


class UsageError(EmbodyError):
    """A command line that cannot be acted on."""


class CheckFailed(EmbodyError):
    """A check ran and failed (for example validation): exit code 1."""

    exit_code = 1


class SafeAbort(EmbodyError):
    """A run stopped on purpose and left the hardware safe (fault, signal, lost port): exit code 1."""

    exit_code = 1
