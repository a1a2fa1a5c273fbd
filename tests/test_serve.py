"""``embody serve`` on loopback with a tiny checkpoint: motion of the right length, 401/413/400/503 with
clear messages, the server still serving afterwards, WebSocket chunks that join, the client's retries."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("aiohttp")

from conftest import SHARED_DATA  # noqa: E402
from serve_toy import cached_checkpoint, speech_clip  # noqa: E402

from embody.cli import main  # noqa: E402
from embody.serve.app import WORKER, BackgroundServer, make_app  # noqa: E402
from embody.serve.client import GestureClient, ServerError, ServerUnavailable  # noqa: E402
from embody.serve.engine import Engine  # noqa: E402
from embody.serve.limits import Limits  # noqa: E402

TOKEN = "test-token-0123456789abcdef"
FAST = {"sampler": "ddim", "steps": 3}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    paths = cached_checkpoint(tmp_path_factory)
    limits = Limits(max_upload_bytes=2_000_000, max_speech_s=20.0, queue_size=1)
    engine = Engine(paths["calm"], "cpu", str(paths["audio_model"]), str(paths["text_model"]), limits,
                    stream_chunk_frames=40, stream_overlap=10)
    engine.warm()
    app = make_app(engine, limits, token=TOKEN)
    with BackgroundServer(app) as srv:
        srv.root = tmp_path_factory.mktemp("serve")
        yield srv


@pytest.fixture(scope="module")
def speech(server):
    wav = SHARED_DATA / "speech" / "tts_24k.wav"
    tsv = SHARED_DATA / "speech" / "tts_24k_words_space_separated.tsv"
    if wav.is_file() and tsv.is_file():
        return wav, tsv, 9.264
    wav, tsv = speech_clip(server.root, 3.0)
    return wav, tsv, 3.0


def client(server, token=TOKEN, **kw) -> GestureClient:
    return GestureClient(server.url, token=token, retries=kw.pop("retries", 0), **kw)


def test_info_names_model_skeleton_fps_device(server):
    info = client(server).info()
    assert info["model"] == "tiny" and info["fps"] == 30.0 and info["device"] == "cpu"
    assert info["skeleton"]["n_joints"] == 83 and "b_root" in info["skeleton"]["joints"]


def test_gestures_returns_motion_as_long_as_the_speech(server, speech):
    wav, tsv, seconds = speech
    motion = client(server).generate(wav, tsv, **FAST)
    assert motion.n_frames == round(seconds * 30) and motion.fps == 30.0
    assert motion.skeleton.n_joints == 83 and np.isfinite(motion.rotations).all()
    bvh = client(server).generate_bytes(wav, tsv, fmt="bvh", **FAST)
    assert bvh.startswith(b"HIERARCHY") and f"Frames: {round(seconds * 30)}".encode() in bvh


def test_missing_or_wrong_token_is_401(server, speech):
    wav, tsv, _ = speech
    with pytest.raises(ServerError, match="401: missing 'Authorization: Bearer") as e:
        client(server, token="").info()
    assert e.value.status == 401
    with pytest.raises(ServerError, match="401: wrong bearer token"):
        client(server, token="not-the-token").generate(wav, tsv, **FAST)


def test_oversize_upload_and_overlong_speech_are_413(server, speech):
    import soundfile as sf

    _, tsv, _ = speech
    big = server.root / "big.wav"
    sf.write(str(big), np.zeros(1_100_000, dtype=np.float32), 16000, subtype="FLOAT")  # 4.4 MB
    with pytest.raises(ServerError, match="413: upload of .* bytes; this server takes at most 2000000") as e:
        client(server).generate(big, tsv)
    assert e.value.status == 413
    long = server.root / "long.wav"
    sf.write(str(long), np.zeros(16000 * 25, dtype=np.int16), 16000)  # 25 s, 0.8 MB
    with pytest.raises(ServerError, match=r"413: audio: 25.0 s of speech; this server takes at most 20 s"):
        client(server).generate(long, tsv)


def test_garbage_audio_and_bad_timings_are_400_and_the_server_keeps_serving(server, speech):
    wav, tsv, seconds = speech
    junk = server.root / "junk.wav"
    junk.write_bytes(b"RIFF\x00\x00garbage" * 100)
    with pytest.raises(ServerError, match="400: audio: not readable as audio") as e:
        client(server).generate(junk, tsv)
    assert e.value.status == 400
    bad = server.root / "bad.tsv"
    bad.write_text("0.1\t0.5\thello\nsoon\tlater\tthere\n")
    with pytest.raises(ServerError, match=r"400: transcript:2: expected 'start<TAB>end<TAB>text'"):
        client(server).generate(wav, bad)
    late = server.root / "late.tsv"
    late.write_text("0.1\t0.5\thello\n40.0\t41.0\tlater\n")
    with pytest.raises(ServerError, match="400: transcript: word 'later' ends at 41 s, after the"):
        client(server).generate(wav, late)
    with pytest.raises(ServerError, match="400: option sampler='euler': expected ddpm or ddim"):
        client(server).generate(wav, tsv, sampler="euler")
    # ... and it still serves
    assert client(server).generate(wav, tsv, **FAST).n_frames == round(seconds * 30)


def test_full_queue_is_503_then_serves_again(server, speech):
    wav, tsv, seconds = speech
    worker = server.app[WORKER]
    release = threading.Event()
    held = [worker.submit(release.wait, 30) for _ in range(2)]  # one running + the queue of 1
    try:
        with pytest.raises(ServerUnavailable, match="server said 503: server busy"):
            client(server, retries=1, backoff_s=0.05).generate(wav, tsv, **FAST)
    finally:
        release.set()
        for f in held:
            f.result(timeout=30)
    assert client(server).generate(wav, tsv, **FAST).n_frames == round(seconds * 30)


def test_websocket_chunks_concatenate_without_seams(server, speech):
    wav, tsv, seconds = speech
    stream = client(server).stream(wav, tsv, **FAST)
    head = stream.header(timeout=60)
    chunks = list(stream)
    total = round(seconds * 30)
    assert head.n_frames == total and len(chunks) >= 2
    assert sum(c.n_frames for c in chunks) == total
    rot = np.concatenate([c.rotations for c in chunks])
    root = np.concatenate([c.root_translation for c in chunks])
    step = np.abs(np.diff(rot, axis=0)).max(axis=(1, 2))
    seams = np.cumsum([c.n_frames for c in chunks])[:-1] - 1  # step from a chunk's last frame to the next's
    inner = np.delete(step, seams)
    assert step[seams].max() <= inner.max() + 1e-9, "a seam jumps more than any step inside a chunk"
    root_step = np.linalg.norm(np.diff(root, axis=0), axis=1)
    assert root_step[seams].max() <= np.delete(root_step, seams).max() + 1e-9


def test_websocket_refuses_without_token_and_reports_bad_audio(server, speech):
    wav, tsv, _ = speech
    with pytest.raises(ServerError, match="401"):
        client(server, token="").stream(wav, tsv).header(timeout=30)
    junk = server.root / "junk2.wav"
    junk.write_bytes(b"\x00\x01" * 500)
    with pytest.raises(ServerError, match="400: audio: not readable as audio"):
        client(server).stream(junk, tsv).header(timeout=30)


def test_client_gives_up_after_bounded_retries():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    c = GestureClient(f"http://127.0.0.1:{port}", retries=2, backoff_s=0.01, connect_timeout_s=1.0)
    with pytest.raises(ServerUnavailable, match=r"no answer after 3 tries") as e:
        c.info()
    assert e.value.exit_code == 1


def test_serve_refuses_to_listen_beyond_loopback_without_a_token(capsys, tmp_path):
    code = main(["serve", "--checkpoint", str(tmp_path / "none.pt"), "--host", "0.0.0.0"])
    err = capsys.readouterr().err
    assert code == 2 and "error: --host 0.0.0.0 listens beyond loopback: a bearer token is required" in err
    short = tmp_path / "token"
    short.write_text("abc\n")
    code = main(["serve", "--checkpoint", "x.pt", "--host", "0.0.0.0", "--token-file", str(short)])
    assert code == 2 and "at least 16 characters" in capsys.readouterr().err
    code = main(["serve", "--checkpoint", str(tmp_path / "none.pt")])  # loopback: gets as far as loading
    assert code == 2 and "checkpoint not found" in capsys.readouterr().err


def test_generate_command_with_server(server, speech, tmp_path, capsys, monkeypatch):
    from embody.motion import read_bvh

    wav, tsv, seconds = speech
    out = tmp_path / "out.bvh"
    monkeypatch.setenv("EMBODY_SERVER_TOKEN", TOKEN)
    code = main(["generate", str(wav), "--transcript", str(tsv), "--server", server.url, "-o", str(out),
                 "--sampler", "ddim", "--steps", "3"])
    assert code == 0, capsys.readouterr().err
    assert read_bvh(out).n_frames == round(seconds * 30)
    monkeypatch.delenv("EMBODY_SERVER_TOKEN")
    code = main(["generate", str(wav), "--transcript", str(tsv), "--server", server.url, "-o", str(out)])
    assert code == 2 and "error: server said 401: missing 'Authorization" in capsys.readouterr().err


def test_malformed_requests_get_4xx_and_the_server_keeps_serving(server, speech):
    import asyncio

    import aiohttp

    wav, tsv, seconds = speech
    auth = {"Authorization": f"Bearer {TOKEN}"}

    async def probe():
        out = {}
        async with aiohttp.ClientSession(headers=auth) as s:
            async with s.post(f"{server.url}/v1/gestures", data=b"not multipart",
                              headers={"Content-Type": "text/plain"}) as r:
                out["text"] = (r.status, (await r.json())["error"])
            body = b"--XX\r\nContent-Disposition: form-data; name=\"audio\"\r\n\r\nabc"  # never terminated
            async with s.post(f"{server.url}/v1/gestures", data=body,
                              headers={"Content-Type": "multipart/form-data; boundary=XX"}) as r:
                out["truncated"] = r.status
            form = aiohttp.FormData()
            form.add_field("audio", wav.read_bytes(), filename="a.wav")
            async with s.post(f"{server.url}/v1/gestures", data=form) as r:
                out["no_transcript"] = (r.status, (await r.json())["error"])
            async with s.post(f"{server.url}/v1/gestures?format=fbx", data=form) as r:
                out["format"] = (r.status, (await r.json())["error"])
            async with s.get(f"{server.url}/v1/nothing") as r:
                out["404"] = r.status
            async with s.ws_connect(f"{server.url}/v1/stream") as ws:
                await ws.send_bytes(b"\x00\x01")
                out["ws_binary_first"] = json.loads((await ws.receive()).data)
            async with s.ws_connect(f"{server.url}/v1/stream") as ws:
                await ws.send_str(json.dumps({"files": ["audio", "transcript"]}))
                await ws.close()  # gone before the files
        return out

    out = asyncio.run(probe())
    assert out["text"][0] == 400 and "expected a multipart/form-data body" in out["text"][1]
    assert 400 <= out["truncated"] < 500
    assert out["no_transcript"][0] == 400
    assert out["no_transcript"][1].startswith("missing multipart file field 'transcript' (fields: audio")
    assert out["format"] == (400, "format='fbx': expected bvh or npz")
    assert out["404"] == 404
    assert out["ws_binary_first"]["type"] == "error" and out["ws_binary_first"]["status"] == 400
    assert client(server).generate(wav, tsv, **FAST).n_frames == round(seconds * 30)


def test_serve_on_a_port_in_use_is_one_error_line(capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["serve", "--checkpoint", "no-such.pt", "--port", str(port)])  # refused before loading
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0]
    assert err[0] == (f"error: --port {port}: 127.0.0.1:{port} is already in use (another `embody serve`?); "
                      "stop it or choose another --port")


def _raw_gestures_request(server, wav, tsv, query):
    """Send a POST /v1/gestures on a plain socket (so the test can hang up); returns the socket."""
    import socket

    boundary = "xyzBOUNDARY"
    parts = b""
    for name, path in (("audio", wav), ("transcript", tsv)):
        disposition = f'form-data; name="{name}"; filename="{name}"'
        parts += (f"--{boundary}\r\nContent-Disposition: {disposition}\r\n"
                  "Content-Type: application/octet-stream\r\n\r\n").encode() + path.read_bytes() + b"\r\n"
    parts += f"--{boundary}--\r\n".encode()
    head = (f"POST /v1/gestures?{query} HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\n"
            f"Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: {len(parts)}\r\n\r\n")
    sock = socket.create_connection((server.host, server.port))
    sock.sendall(head.encode() + parts)
    return sock


def _wait_until(condition, what, bound_s=30.0):
    import time

    deadline = time.monotonic() + bound_s  # a bound for a busy machine, not a timing assertion
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert condition(), what


def test_an_abandoned_http_job_is_dropped_from_the_queue(server, speech):
    wav, tsv, seconds = speech
    worker = server.app[WORKER]
    release = threading.Event()
    running = worker.submit(release.wait, 60)  # the GPU is busy: the next request waits in the queue
    try:
        sock = _raw_gestures_request(server, wav, tsv, "sampler=ddim&steps=3")
        _wait_until(lambda: worker.jobs == 2, "the request never reached the queue")
        sock.close()  # the client gives up
        _wait_until(lambda: worker.jobs == 1, "the abandoned job stayed in the queue")
    finally:
        release.set()
        running.result(timeout=30)
    assert client(server).generate(wav, tsv, **FAST).n_frames == round(seconds * 30)


def test_an_abandoned_running_http_job_stops_sampling(server, speech):
    import time

    from embody.serve.app import ENGINE

    wav, tsv, seconds = speech
    worker = server.app[WORKER]
    calls, started = [], threading.Event()

    def slow_gpu(_module, _inputs):  # each denoiser call takes 50 ms: a job long enough to walk away from
        calls.append(1)
        started.set()
        time.sleep(0.05)

    hook = server.app[ENGINE].gen.model.register_forward_pre_hook(slow_gpu)
    try:
        client(server).generate(wav, tsv, sampler="ddim", steps=20)
        full = len(calls)
        calls.clear()
        started.clear()
        sock = _raw_gestures_request(server, wav, tsv, "sampler=ddim&steps=20")
        assert started.wait(30), "the job never started"
        sock.close()
        _wait_until(lambda: worker.jobs == 0, "the abandoned job kept its slot")
    finally:
        hook.remove()
    assert len(calls) < full / 2, f"{len(calls)} of {full} denoiser calls ran after the client left"
    assert client(server).generate(wav, tsv, **FAST).n_frames == round(seconds * 30)
