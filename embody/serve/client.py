"""The runtime's client of ``embody serve`` (no torch): whole motions and streamed chunks.

Bounded retries: connection failures and 503 (queue full) are retried with exponential back-off,
``retries`` times; a 4xx is the request's fault and never retried. Every wait has a timeout. A
stream is only retried before its first chunk arrived: once motion is flowing, a lost connection
is ``StreamLost`` (a ``SafeAbort``), and the consumer (``embody.perform``) ramps the robot to rest.
"""

from __future__ import annotations

import asyncio
import json
import os
import queue
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from embody.errors import EmbodyError, SafeAbort

FILE_FIELDS = ("audio", "transcript", "interlocutor_audio", "interlocutor_transcript")


class ServerError(EmbodyError):
    """The server refused the request (4xx: bad input, exit 2) or gave up (5xx after retries)."""

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        self.status = status


class ServerUnavailable(ServerError):
    """No answer after the retries (connection refused, timeouts, 503): exit 1, nothing was wrong with
    the input and nothing moved."""

    exit_code = 1


class StreamLost(SafeAbort):
    """The stream broke after motion had started to flow (exit 1: the consumer stopped safely)."""


def token_from_env() -> str | None:
    tok = os.environ.get("EMBODY_SERVER_TOKEN")
    return tok.strip() if tok else None


@dataclass
class StreamHeader:
    fps: float
    n_frames: int
    skeleton: Any  # embody.motion.Skeleton
    reference: Any  # embody.motion.Motion (1 frame): the training skeleton's reference pose
    chunk_frames: int
    overlap: int


def _reference(bvh_text: str):
    from embody.motion import read_bvh

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "skeleton.bvh"
        p.write_text(bvh_text)
        return read_bvh(p)


class GestureClient:
    def __init__(self, url: str, token: str | None = None, *, timeout_s: float = 300.0,
                 connect_timeout_s: float = 5.0, retries: int = 3, backoff_s: float = 0.5,
                 chunk_timeout_s: float = 60.0):  # fmt: skip
        if not url.startswith(("http://", "https://")):
            raise ServerError(f"--server {url!r}: expected http://HOST:PORT or https://HOST:PORT")
        self.url = url.rstrip("/")
        self.token = token if token is not None else token_from_env()
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.retries = max(0, int(retries))
        self.backoff_s = backoff_s
        self.chunk_timeout_s = chunk_timeout_s

    # ------------------------------------------------------------------------------------ common
    def _headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def _timeout(self):
        import aiohttp

        return aiohttp.ClientTimeout(total=self.timeout_s, sock_connect=self.connect_timeout_s)

    async def _retrying(self, attempt):
        """Run ``attempt()``; retry connection errors, timeouts and 503, at most ``retries`` times."""
        import aiohttp

        last = "no attempt"
        for k in range(self.retries + 1):
            if k:
                await asyncio.sleep(self.backoff_s * 2 ** (k - 1))
            try:
                return await attempt()
            except ServerError as exc:
                if exc.status != 503:
                    raise
                last = str(exc)
            except (TimeoutError, aiohttp.ClientConnectionError, OSError) as exc:
                last = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise ServerUnavailable(f"{self.url}: no answer after {self.retries + 1} tries ({last})")

    @staticmethod
    async def _fail(resp) -> None:
        try:
            body = await resp.json(content_type=None)
            message = body.get("error") or str(body)
        except Exception:  # noqa: BLE001 - a proxy's HTML page, say
            message = (await resp.text())[:200]
        raise ServerError(f"server said {resp.status}: {message}", status=resp.status)

    # -------------------------------------------------------------------------------------- info
    def info(self) -> dict[str, Any]:
        import aiohttp

        async def attempt():
            async with aiohttp.ClientSession(timeout=self._timeout(), headers=self._headers()) as s:
                async with s.get(f"{self.url}/v1/info") as resp:
                    if resp.status != 200:
                        await self._fail(resp)
                    return await resp.json()

        return asyncio.run(self._retrying(attempt))

    # ---------------------------------------------------------------------------------- generate
    @staticmethod
    def _files(audio, transcript, interlocutor_audio, interlocutor_transcript) -> dict[str, bytes]:
        files = {}
        for name, p in zip(FILE_FIELDS, (audio, transcript, interlocutor_audio, interlocutor_transcript),
                           strict=True):  # fmt: skip
            if p is None:
                continue
            p = Path(p)
            if not p.is_file():
                raise ServerError(f"{p}: {name.replace('_', ' ')} file not found")
            files[name] = p.read_bytes()
        return files

    def generate_bytes(self, audio, transcript, *, interlocutor_audio=None, interlocutor_transcript=None,
                       fmt: str = "npz", **options) -> bytes:  # fmt: skip
        """``POST /v1/gestures``: the motion file's bytes (``fmt`` bvh or npz)."""
        import aiohttp

        files = self._files(audio, transcript, interlocutor_audio, interlocutor_transcript)
        params = {"format": fmt, **{k: str(v) for k, v in options.items() if v is not None}}

        async def attempt():
            form = aiohttp.FormData()
            for name, data in files.items():
                form.add_field(name, data, filename=name, content_type="application/octet-stream")
            async with aiohttp.ClientSession(timeout=self._timeout(), headers=self._headers()) as s:
                async with s.post(f"{self.url}/v1/gestures", data=form, params=params) as resp:
                    if resp.status != 200:
                        await self._fail(resp)
                    return await resp.read()

        return asyncio.run(self._retrying(attempt))

    def generate(self, audio, transcript, **kwargs):
        """The whole motion as an ``embody.motion.Motion``."""
        from embody.motion import load_motion

        data = self.generate_bytes(audio, transcript, fmt="npz", **kwargs)
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "motion.npz"
            p.write_bytes(data)
            return load_motion(p)

    # ------------------------------------------------------------------------------------ stream
    def stream(self, audio, transcript, *, interlocutor_audio=None, interlocutor_transcript=None,
               **options) -> MotionStream:  # fmt: skip
        """``/v1/stream``: a ``MotionStream`` (header, then ``Motion`` chunks as they are generated)."""
        files = self._files(audio, transcript, interlocutor_audio, interlocutor_transcript)
        return MotionStream(self, files, {k: v for k, v in options.items() if v is not None})


class MotionStream:
    """Iterate for ``embody.motion.Motion`` chunks; ``header`` blocks until the server's header came.

    The WebSocket runs on a private event loop in a thread; chunks cross to the caller through a
    queue, so the caller's loop (the streamer's 30 Hz clock) never waits on the network.
    """

    _END = object()

    def __init__(self, client: GestureClient, files: dict[str, bytes], options: dict[str, Any]):
        self.client = client
        self.files = files
        self.options = options
        self._q: queue.Queue = queue.Queue()
        self._header: StreamHeader | None = None
        self._header_ready = threading.Event()
        self._stop = threading.Event()
        self.frames_received = 0
        self._thread = threading.Thread(target=self._run, name="embody-client-stream", daemon=True)
        self._thread.start()

    # -- network thread
    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - everything is handed to the consumer
            self._q.put(exc)
        finally:
            self._header_ready.set()

    async def _main(self) -> None:
        import aiohttp

        c = self.client

        async def attempt():
            timeout = aiohttp.ClientTimeout(total=None, sock_connect=c.connect_timeout_s)
            async with aiohttp.ClientSession(timeout=timeout, headers=c._headers()) as s:  # noqa: SLF001
                try:
                    ws = await s.ws_connect(f"{c.url}/v1/stream", heartbeat=20.0,
                                            max_msg_size=256 * 1024 * 1024)  # fmt: skip
                except aiohttp.WSServerHandshakeError as exc:
                    raise ServerError(f"server said {exc.status}: {exc.message}", status=exc.status) from None
                async with ws:
                    await ws.send_str(json.dumps({"files": list(self.files), **self.options}))
                    for data in self.files.values():
                        await ws.send_bytes(data)
                    await self._receive(ws)

        await c._retrying(attempt)  # noqa: SLF001 - errors after the upload are never retried (_receive)

    def _lost(self, why: str) -> EmbodyError:
        if self.frames_received:
            return StreamLost(f"gesture stream from {self.client.url} lost after {self.frames_received} "
                              f"frames ({why})")  # fmt: skip
        return ServerUnavailable(f"gesture stream from {self.client.url} lost before any motion ({why})")

    async def _receive(self, ws) -> None:
        import aiohttp

        c = self.client
        while not self._stop.is_set():
            try:
                msg = await ws.receive(timeout=c.chunk_timeout_s)
            except TimeoutError:
                raise self._lost(f"no message for {c.chunk_timeout_s:g} s") from None
            except (aiohttp.ClientError, OSError) as exc:
                raise self._lost(f"{type(exc).__name__}: {exc}") from None
            if msg.type == aiohttp.WSMsgType.TEXT:
                data = json.loads(msg.data)
                kind = data.get("type")
                if kind == "header":
                    ref = _reference(data["skeleton_bvh"])
                    self._header = StreamHeader(float(data["fps"]), int(data["n_frames"]), ref.skeleton, ref,
                                                int(data["chunk_frames"]), int(data["overlap"]))  # fmt: skip
                    self._header_ready.set()
                elif kind == "end":
                    self._q.put(self._END)
                    return
                elif kind == "error":
                    err = ServerError(f"server said {data.get('status')}: {data.get('error')}",
                                      status=data.get("status"))  # fmt: skip
                    if self.frames_received:
                        raise StreamLost(f"gesture stream stopped by the server after {self.frames_received} "
                                         f"frames: {data.get('error')}")  # fmt: skip
                    raise err
            elif msg.type == aiohttp.WSMsgType.BINARY:
                if self._header is None:
                    raise self._lost("a chunk before the header")
                self._q.put(self._chunk(msg.data))
            else:  # CLOSE, CLOSED, ERROR before "end"
                raise self._lost(f"connection closed ({msg.type.name.lower()})")

    def _chunk(self, data: bytes):
        import io

        from embody.motion import Motion

        h = self._header
        assert h is not None
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            start = int(z["start"])
            if start != self.frames_received:
                raise self._lost(f"chunk starts at frame {start}, expected {self.frames_received}")
            tr = z["translations"] if "translations" in z.files else None
            m = Motion(h.skeleton, h.fps, z["root_translation"], z["rotations"], tr)
        self.frames_received += m.n_frames
        return m

    # -- consumer side
    def header(self, timeout: float | None = None) -> StreamHeader:
        if not self._header_ready.wait(timeout):
            raise ServerUnavailable(f"{self.client.url}: no stream header within {timeout:g} s")
        if self._header is None:
            item = self._q.get()
            if isinstance(item, BaseException):
                raise item
            raise ServerUnavailable(f"{self.client.url}: stream ended without a header")
        return self._header

    def next_chunk(self, timeout: float | None = None):
        """The next ``Motion`` chunk, ``None`` at the end; raises the stream's error (``StreamLost``...)."""
        try:
            item = self._q.get(timeout=timeout)
        except queue.Empty:
            raise self._lost(f"no chunk within {timeout:g} s") from None
        if item is self._END:
            self._q.put(self._END)  # idempotent end
            return None
        if isinstance(item, BaseException):
            raise item
        return item

    def __iter__(self) -> Iterator:
        while True:
            chunk = self.next_chunk(self.client.chunk_timeout_s + 5.0)
            if chunk is None:
                return
            yield chunk

    def close(self) -> None:
        self._stop.set()
