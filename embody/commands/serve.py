"""``embody serve --checkpoint C``: the gesture model as an HTTP + WebSocket service on the GPU host."""

from __future__ import annotations

import argparse
import logging
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="serve a gesture checkpoint over HTTP/WebSocket (GPU host)")
    p.add_argument("--checkpoint", required=True, help="gesture checkpoint (.pt), or 'demo'")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; any other needs --token-file)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765)")
    p.add_argument("--token-file", help="file holding the bearer token clients must send")
    p.add_argument("--device", help="cpu, cuda, cuda:1 ... (default: cuda when available)")
    p.add_argument("--audio-model", help="data2vec audio: local folder or HF id (default: the checkpoint's)")
    p.add_argument("--text-model", help="data2vec text: a local folder or HF id (default: the checkpoint's)")
    p.add_argument("--max-upload-mb", type=float, default=50.0, help="largest request body (default 50 MB)")
    p.add_argument("--max-speech-s", type=float, default=120.0, help="longest speech per request (120 s)")
    p.add_argument("--queue", type=int, default=4, help="jobs that may wait behind the running one (4)")
    p.add_argument("--stream-chunk", type=int, default=90, help="frames per streamed chunk (90 = 3 s)")
    p.add_argument("--stream-overlap", type=int, default=20,
                   help="frames each streamed chunk continues from the previous (default 20)")
    p.set_defaults(func=run)


def _check_port_free(host: str, port: int) -> None:
    """An address already in use is one line, before the model loads (not aiohttp's OSError 98)."""
    import errno
    import socket

    from embody.errors import UsageError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise UsageError(f"--host {host}: cannot resolve ({exc.strerror})") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as aiohttp binds
        try:
            sock.bind(addr)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise UsageError(f"--port {port}: {host}:{port} is already in use (another `embody serve`?); "
                                 "stop it or choose another --port") from None
            raise UsageError(f"--host {host} --port {port}: cannot listen ({exc.strerror})") from None


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError
    from embody.serve.auth import check_bind, read_token_file
    from embody.serve.limits import Limits

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: expected 0..65535")
    if args.max_upload_mb <= 0 or args.max_speech_s <= 0 or args.queue < 0:
        raise UsageError("--max-upload-mb and --max-speech-s must be positive, --queue >= 0")
    token = read_token_file(args.token_file) if args.token_file else None
    check_bind(args.host, token)  # before loading anything: a refused start is instant
    _check_port_free(args.host, args.port)
    limits = Limits(max_upload_bytes=int(args.max_upload_mb * 1024 * 1024), max_speech_s=args.max_speech_s,
                    queue_size=args.queue)  # fmt: skip

    from embody.perform import checkpoint_sources
    from embody.serve.app import make_app, serve_forever
    from embody.serve.engine import Engine

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)  # fmt: skip
    ckpt, audio_model, text_model = checkpoint_sources(args.checkpoint, args.audio_model, args.text_model)
    engine = Engine(ckpt, args.device, audio_model, text_model, limits, args.stream_chunk,
                    args.stream_overlap)
    engine.warm()
    info = engine.info()
    print(f"model {info['model']} ({info['checkpoint']}) on {info['device']}, "
          f"{info['skeleton']['n_joints']} joints at {info['fps']:g} fps; "
          f"token {'required' if token else 'not required (loopback)'}", file=sys.stderr, flush=True)
    try:
        serve_forever(make_app(engine, limits, token), args.host, args.port)
    except OSError as exc:  # taken while the model loaded
        raise UsageError(f"--host {args.host} --port {args.port}: cannot listen "
                         f"({exc.strerror or exc})") from None
    return 0
