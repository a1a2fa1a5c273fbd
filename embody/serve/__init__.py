"""The GPU-host gesture service (``embody serve``): an aiohttp HTTP + WebSocket API over one
``GestureGenerator``.

Modules: ``limits`` (upload size, speech duration, queue), ``auth`` (loopback rule, bearer token),
``worker`` (one GPU job at a time, bounded queue), ``engine`` (uploads -> features -> motion; the only
module that imports torch), ``app`` (routes, errors, the server). The runtime's client is
``embody.serve.client`` (no torch), so ``perform --server`` runs on a robot computer.

This package's ``__init__`` imports nothing heavy: ``embody generate --server`` uses
``remote_generate`` from here.
"""

from __future__ import annotations

import os
from pathlib import Path


def remote_generate(
    server: str,
    speech: str | os.PathLike,
    transcript: str | os.PathLike,
    output: str | os.PathLike,
    *,
    interlocutor_audio: str | os.PathLike | None = None,
    interlocutor_transcript: str | os.PathLike | None = None,
    token: str | None = None,
    **sample_options,
) -> Path:
    """``embody generate --server URL``: the motion for ``speech`` from a server, written as BVH."""
    from embody.motion import write_bvh
    from embody.serve.client import GestureClient

    client = GestureClient(server, token=token)
    motion = client.generate(
        speech, transcript, interlocutor_audio=interlocutor_audio,
        interlocutor_transcript=interlocutor_transcript, **sample_options,
    )  # fmt: skip
    out = Path(output)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bvh(motion, out)
    return out
