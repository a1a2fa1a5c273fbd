"""The HTTP API on aiohttp: ``GET /v1/info``, ``POST /v1/gestures``, ``GET /v1/stream`` (WebSocket).

Why aiohttp: a well-kept asyncio framework with multipart parsing, WebSockets, streaming request
bodies and a test-friendly ``AppRunner`` built in, in one dependency (no ASGI server on top). The
event loop only parses uploads and writes replies; the model runs in ``GpuWorker``'s thread, so a
slow job never stops the server answering ``/v1/info``, 401s, 413s or 503s.

Every error is JSON ``{"error": message, "status": code}``; any unexpected exception in a request is a
500 for that request only (the middleware), never the end of the server.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import threading
import time
from typing import Any

from aiohttp import WSMsgType, web

from embody.serve.auth import check_request
from embody.serve.engine import FILE_FIELDS, SampleOptions, Upload, chunk_bytes, motion_bytes, new_upload
from embody.serve.limits import Busy, Limits, RequestError, TooLarge
from embody.serve.worker import GpuWorker

log = logging.getLogger("embody.serve")

ENGINE = web.AppKey("engine", object)
WORKER = web.AppKey("worker", GpuWorker)
TOKEN = web.AppKey("token", object)
LIMITS = web.AppKey("limits", Limits)


def _error(status: int, message: str) -> web.Response:
    return web.json_response({"error": message, "status": status}, status=status)


@web.middleware
async def errors(request: web.Request, handler):
    try:
        check_request(request.headers.get("Authorization"), request.app[TOKEN])
        return await handler(request)
    except RequestError as exc:
        return _error(exc.status, str(exc))
    except web.HTTPException as exc:
        if exc.status >= 400:
            return _error(exc.status, exc.reason if exc.text is None else exc.text.strip())
        raise
    except asyncio.CancelledError:
        raise
    except Exception as exc:  # noqa: BLE001 - one request fails, the server stays up
        log.exception("request %s %s failed", request.method, request.path)
        return _error(500, f"internal error: {type(exc).__name__}: {exc}"[:300])


# ---------------------------------------------------------------------------------------- uploads
async def _read_multipart(request: web.Request, limits: Limits) -> Upload:
    if request.content_length is not None and request.content_length > limits.max_upload_bytes:
        raise TooLarge(f"upload of {request.content_length} bytes; this server takes at most "
                       f"{limits.max_upload_bytes} bytes per request")
    if not request.content_type.startswith("multipart/"):
        raise RequestError(f"expected a multipart/form-data body (files audio, transcript), got "
                           f"{request.content_type or 'none'}")
    up = new_upload()
    try:
        reader = await request.multipart()
        total = 0
        while True:
            part = await reader.next()
            if part is None:
                break
            name = part.name or ""
            if name not in FILE_FIELDS:
                await part.release()
                continue
            if name in up.files:
                raise RequestError(f"field {name!r} given twice")
            path = up.folder / name
            with open(path, "wb") as fh:
                while True:
                    block = await part.read_chunk(1 << 16)
                    if not block:
                        break
                    total += len(block)
                    if total > limits.max_upload_bytes:
                        raise TooLarge(f"upload larger than {limits.max_upload_bytes} bytes, the limit")
                    fh.write(block)
            up.files[name] = path
        return up
    except RequestError:
        up.close()
        raise
    except (ValueError, AssertionError) as exc:  # malformed multipart framing
        up.close()
        raise RequestError(f"malformed multipart body: {exc}") from None
    except BaseException:
        up.close()
        raise


async def _prepare(app: web.Application, up: Upload) -> None:
    """Cheap checks in a thread (reading a large WAV header or transcript must not stall the loop)."""
    await asyncio.to_thread(app[ENGINE].check, up)


# ----------------------------------------------------------------------------------------- routes
async def info(request: web.Request) -> web.Response:
    app = request.app
    data = dict(app[ENGINE].info())
    data["queue"] = {"jobs": app[WORKER].jobs, "size": app[WORKER].queue_size}
    return web.json_response(data)


async def gestures(request: web.Request) -> web.StreamResponse:
    app = request.app
    fmt = request.query.get("format", "bvh")
    if fmt not in ("bvh", "npz"):
        raise RequestError(f"format={fmt!r}: expected bvh or npz")
    opts = SampleOptions.parse(dict(request.query))
    if app[WORKER].full():  # refuse before reading a large body
        raise Busy(f"server busy: the queue of {app[WORKER].queue_size} is full; retry later")
    up = await _read_multipart(request, app[LIMITS])
    with up:
        await _prepare(app, up)
        t0 = time.perf_counter()
        motion = await _job_unless_client_gone(request, app[WORKER], app[ENGINE].generate, up, opts)
        seconds = time.perf_counter() - t0
        body = await asyncio.to_thread(motion_bytes, motion, fmt)
    headers = {"X-Embody-Frames": str(motion.n_frames), "X-Embody-Fps": f"{motion.fps:g}",
               "X-Embody-Seconds": f"{seconds:.3f}"}  # fmt: skip
    ctype = "text/plain" if fmt == "bvh" else "application/octet-stream"
    return web.Response(body=body, content_type=ctype, headers=headers)


def _client_gone(request: web.Request) -> bool:
    transport = request.transport
    return transport is None or transport.is_closing()


async def _job_unless_client_gone(request: web.Request, worker: GpuWorker, fn, *args):
    """Run ``fn(*args, cancel)`` as a GPU job, watching the client: when it hangs up, a job still
    waiting in the queue is dropped and a running one is told to stop (``cancel``), as the WebSocket
    path stops its stream, so abandoned requests do not hold up those still waiting."""
    cancel = threading.Event()
    future = worker.submit(fn, *args, cancel)
    wrapped = asyncio.wrap_future(future)
    while True:
        done, _ = await asyncio.wait({wrapped}, timeout=0.2)
        if done:
            return wrapped.result()
        if _client_gone(request):
            cancel.set()
            dropped = worker.cancel(future)
            log.info("gestures client gone; job %s", "dropped from the queue" if dropped else "stopped")
            # nobody reads the stopped job's JobCancelled; retrieve it so asyncio does not warn
            wrapped.add_done_callback(lambda f: f.cancelled() or f.exception())
            raise asyncio.CancelledError


async def stream(request: web.Request) -> web.StreamResponse:
    """WebSocket: the client sends a JSON text message ``{"files": [names...], options...}`` and then one
    binary message per named file; the server answers a JSON ``header``, one binary ``.npz`` message
    per chunk as it is generated, and a JSON ``end`` (or a JSON ``error`` with a status, then closes)."""
    app = request.app
    if app[WORKER].full():
        raise Busy(f"server busy: the queue of {app[WORKER].queue_size} is full; retry later")
    limits = app[LIMITS]
    ws = web.WebSocketResponse(max_msg_size=limits.max_upload_bytes + 4096, heartbeat=20.0)
    await ws.prepare(request)
    up: Upload | None = None
    cancel = threading.Event()
    try:
        up, opts = await _ws_upload(ws, limits)
        await _prepare(app, up)
        engine = app[ENGINE]
        queue = app[WORKER].stream(lambda: engine.stream(up, opts), cancel)
        ref = engine.reference()
        await ws.send_str(json.dumps({
            "type": "header", "fps": engine.gen.fps, "n_frames": engine.n_frames(up),
            "skeleton_bvh": engine.gen.ckpt["skeleton_bvh"], "joints": list(ref.skeleton.names),
            "chunk_frames": engine.chunk_frames, "overlap": engine.overlap,
        }))  # fmt: skip
        frames = 0
        t0 = time.perf_counter()
        while True:
            item = await queue.get()
            if isinstance(item, StopIteration):
                break
            if isinstance(item, BaseException):
                raise item
            start, chunk = item
            await ws.send_bytes(chunk_bytes(start, chunk))
            frames = start + chunk.n_frames
        await ws.send_str(json.dumps({"type": "end", "frames": frames,
                                      "seconds": round(time.perf_counter() - t0, 3)}))  # fmt: skip
    except RequestError as exc:
        await _ws_error(ws, exc.status, str(exc))
    except ConnectionResetError:  # the client went away mid-stream: stop generating, nothing to answer
        log.info("stream client gone; job cancelled")
    except asyncio.CancelledError:
        cancel.set()
        raise
    except Exception as exc:  # noqa: BLE001
        log.exception("stream failed")
        await _ws_error(ws, 500, f"internal error: {type(exc).__name__}: {exc}"[:300])
    finally:
        cancel.set()
        if up is not None:
            up.close()
        with contextlib.suppress(Exception):
            await ws.close()
    return ws


async def _ws_upload(ws: web.WebSocketResponse, limits: Limits) -> tuple[Upload, SampleOptions]:
    msg = await ws.receive(timeout=60.0)
    if msg.type != WSMsgType.TEXT:
        raise RequestError("stream: first message must be JSON text {\"files\": [...], options}")
    try:
        head = json.loads(msg.data)
        names = list(head.get("files") or [])
    except (ValueError, AttributeError, TypeError):
        raise RequestError("stream: first message is not a JSON object with a 'files' list") from None
    bad = [n for n in names if n not in FILE_FIELDS]
    if bad or len(set(names)) != len(names):
        raise RequestError(f"stream: files must be distinct, among {', '.join(FILE_FIELDS)}; got {names}")
    opts = SampleOptions.parse({k: v for k, v in head.items() if k != "files"})
    up = new_upload()
    try:
        total = 0
        for name in names:
            msg = await ws.receive(timeout=60.0)
            if msg.type == WSMsgType.ERROR or msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING,
                                                           WSMsgType.CLOSED):
                if msg.type == WSMsgType.ERROR and "size" in str(ws.exception() or ""):
                    raise TooLarge(f"stream: a file larger than {limits.max_upload_bytes} bytes")
                raise RequestError(f"stream: connection closed before file {name!r} arrived")
            if msg.type != WSMsgType.BINARY:
                raise RequestError(f"stream: expected file {name!r} as a binary message")
            total += len(msg.data)
            if total > limits.max_upload_bytes:
                raise TooLarge(f"upload larger than {limits.max_upload_bytes} bytes, this server's limit")
            (up.folder / name).write_bytes(msg.data)
            up.files[name] = up.folder / name
        return up, opts
    except BaseException:
        up.close()
        raise


async def _ws_error(ws: web.WebSocketResponse, status: int, message: str) -> None:
    with contextlib.suppress(Exception):
        if not ws.closed:
            await ws.send_str(json.dumps({"type": "error", "status": status, "error": message}))


# -------------------------------------------------------------------------------------- the app
def make_app(engine: Any, limits: Limits | None = None, token: str | None = None) -> web.Application:
    limits = limits or getattr(engine, "limits", None) or Limits()
    # aiohttp's own body limit as a backstop for any route that reads a whole body
    app = web.Application(middlewares=[errors], client_max_size=limits.max_upload_bytes + 65536)
    app[ENGINE] = engine
    app[LIMITS] = limits
    app[TOKEN] = token
    app[WORKER] = GpuWorker(limits.queue_size)
    app.router.add_get("/v1/info", info)
    app.router.add_post("/v1/gestures", gestures)
    app.router.add_get("/v1/stream", stream)

    async def _shutdown(app: web.Application) -> None:
        app[WORKER].shutdown()

    app.on_shutdown.append(_shutdown)
    return app


class BackgroundServer:
    """The app served from a thread with its own event loop (tests, benchmarks, ``perform`` demos)."""

    def __init__(self, app: web.Application, host: str = "127.0.0.1", port: int = 0):
        self.app, self.host, self.port = app, host, port
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="embody-serve", daemon=True)
        self._runner: web.AppRunner | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self) -> BackgroundServer:
        self._thread.start()
        asyncio.run_coroutine_threadsafe(self._start(), self._loop).result(timeout=30)
        return self

    async def _start(self) -> None:
        self._runner = web.AppRunner(self.app, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        self.port = site._server.sockets[0].getsockname()[1]  # noqa: SLF001 - the bound ephemeral port

    def stop(self) -> None:
        if self._runner is not None:
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(self._runner.cleanup(), self._loop).result(timeout=30)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)

    def __enter__(self) -> BackgroundServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve_forever(app: web.Application, host: str, port: int) -> None:
    """Serve until SIGINT/SIGTERM (aiohttp's run_app handles both and shuts down cleanly)."""
    web.run_app(app, host=host, port=port, print=lambda msg: print(msg, flush=True),
                access_log=log, handle_signals=True)  # fmt: skip
