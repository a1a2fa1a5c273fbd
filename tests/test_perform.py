"""``embody perform`` end to end against the emulator with a tiny checkpoint: local and server generation,
a failed validation never streamed, live mode, and a connection dropped mid-stream stopping with a ramp
(checked from the emulator's own record of what the servos received). The offline runs stream to the
emulator in this process on a simulated clock (the ``loopback`` fixture); live runs follow a server that
streams in real time, so they use ``--port sim`` (the emulator in its own process) on the real clock and
are marked ``realtime`` (run at normal priority beside the nice-5 parallel pass: a busy core can starve
that emulator)."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("aiohttp")
pytest.importorskip("sim.servos.runner")

from serve_toy import cached_checkpoint, speech_clip, strict_robot  # noqa: E402

from embody.cli import main  # noqa: E402
from embody.robot import load_robot  # noqa: E402
from embody.serve.app import BackgroundServer, make_app  # noqa: E402
from embody.serve.engine import Engine  # noqa: E402

FAST = ["--sampler", "ddim", "--steps", "3", "--no-audio"]
ROBOT = load_robot("op3")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    paths = cached_checkpoint(tmp_path_factory)
    root = tmp_path_factory.mktemp("perform")
    wav, tsv = speech_clip(root, 2.0)
    engine = Engine(paths["calm"], "cpu", str(paths["audio_model"]), str(paths["text_model"]),
                    stream_chunk_frames=24, stream_overlap=6)
    engine.warm()
    with BackgroundServer(make_app(engine)) as srv:
        models = ["--audio-model", str(paths["audio_model"]), "--text-model", str(paths["text_model"])]
        yield {"paths": paths, "wav": wav, "tsv": tsv, "server": srv, "engine": engine, "root": root,
               "models": models}


def _telemetry(path):
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    return [x for x in lines if "tick" in x], lines[-1]["summary"]


def test_perform_with_a_local_checkpoint_streams_to_the_emulator(setup, tmp_path, capsys, loopback):
    s = setup
    tel, traj, report = tmp_path / "t.jsonl", tmp_path / "traj.npz", tmp_path / "report.json"
    loopback.start("op3")  # the emulator in this process, on the streaming loop's simulated clock
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", "op3",
                 "--checkpoint", str(s["paths"]["calm"]), "--port", loopback.port, "--telemetry", str(tel),
                 "--trajectory-out", str(traj), "--report", str(report), "--device", "cpu", *s["models"],
                 "--render", str(tmp_path / "v.mp4"), "--motion-out", str(tmp_path / "m.bvh"), *FAST])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "PASSED: op3, 60 frames" in err and "stream completed" in err
    assert (tmp_path / "v.mp4").stat().st_size > 1000 and f"video: {tmp_path / 'v.mp4'}" in err
    assert (tmp_path / "m.bvh").read_text().startswith("HIERARCHY")
    ticks, summary = _telemetry(tel)
    assert not summary["aborted"] and len(ticks) >= 60
    assert json.loads(report.read_text())["passed"] is True
    assert [c for c in loopback.commands() if c.get("item") == "Goal_Position"]  # the servos got the goals
    with np.load(traj) as z:
        assert z["positions"].shape == (60, len(ROBOT.joints))


def test_perform_through_the_server_with_an_avatar(setup, tmp_path, capsys, loopback):
    from embody.avatar.receiver import VMCRecorder

    s = setup
    tel = tmp_path / "t.jsonl"
    loopback.start("op3")
    with VMCRecorder() as rec:
        code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", "op3",
                     "--server", s["server"].url, "--telemetry", str(tel), "--port", loopback.port,
                     "--avatar", f"127.0.0.1:{rec.port}", *FAST])
        err = capsys.readouterr().err
        assert code == 0, err
        ticks, summary = _telemetry(tel)
        assert rec.wait_for(60 - summary["missed_deadlines"])
    assert f"generating motion (server {s['server'].url})" in err and "stream completed" in err
    assert rec.frames[0].bones  # VRM bones of the same motion, on the streamer's clock


def test_a_trajectory_that_fails_validation_is_never_streamed(setup, tmp_path, capsys):
    s = setup
    tel = tmp_path / "t.jsonl"
    strict = str(strict_robot(tmp_path))
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", strict,
                 "--server", s["server"].url, "--telemetry", str(tel), "--report", str(tmp_path / "r.json"),
                 *FAST])
    err = capsys.readouterr().err
    assert code == 1
    assert "error: the trajectory failed validation in MuJoCo; nothing was streamed" in err
    assert "tracking_max" in err and "FAIL" in err and "Traceback" not in err
    assert not tel.exists()  # the streamer never started
    assert json.loads((tmp_path / "r.json").read_text())["passed"] is False


def test_bad_usage_is_exit_2(setup, tmp_path, capsys):
    s = setup
    base = ["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", "op3"]
    assert main([*base, "--checkpoint", "x.pt", "--live"]) == 2
    assert "--live streams from a server" in capsys.readouterr().err
    assert main(["perform", str(tmp_path / "no.wav"), "--transcript", str(s["tsv"]), "--robot", "op3",
                 "--server", s["server"].url]) == 2
    assert "no.wav: speech file not found" in capsys.readouterr().err
    assert main([*base, "--server", "ftp://x"]) == 2
    assert "expected http://HOST:PORT" in capsys.readouterr().err
    assert main([*base, "--server", s["server"].url, "--live", "--avatar", "127.0.0.1:1"]) == 2
    assert "--avatar needs the whole motion first" in capsys.readouterr().err


@pytest.mark.slow  # live: the server streams in real time, the robot follows on the real clock
@pytest.mark.realtime
def test_live_perform_measures_first_command_latency(setup, tmp_path, capsys):
    s = setup
    tel = tmp_path / "t.jsonl"
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", "op3", "--live",
                 "--server", s["server"].url, "--telemetry", str(tel), *FAST])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "latency: first servo command" in err and "after the first audio frame was sent" in err
    ticks, summary = _telemetry(tel)
    assert not summary["aborted"] and len(ticks) >= 60


class CuttingProxy:
    """A TCP proxy to the server that, when ``cut()`` is called, resets both connections (a dropped
    network link mid-stream, not a clean close)."""

    def __init__(self, upstream_port: int):
        self.upstream = upstream_port
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.socks: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                a, _ = self.listener.accept()
            except OSError:
                return
            b = socket.create_connection(("127.0.0.1", self.upstream))
            self.socks += [a, b]
            for x, y in ((a, b), (b, a)):
                threading.Thread(target=self._pipe, args=(x, y), daemon=True).start()

    @staticmethod
    def _pipe(src, dst):
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass

    def cut(self):
        for s in self.socks:  # shutdown wakes the pipe threads' recv; close with linger 0 then resets
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()
        self.listener.close()


@pytest.mark.slow  # live: the server streams in real time, the robot follows on the real clock
@pytest.mark.realtime
def test_dropped_connection_mid_live_stream_ramps_to_rest(setup, tmp_path, capsys, monkeypatch):
    from embody.servo.tables import table_for
    from embody.servo.units import JointCodec

    s = setup
    engine = s["engine"]
    proxy = CuttingProxy(s["server"].port)
    original = engine.stream

    def stream_then_drop(up, opts):
        for k, item in enumerate(original(up, opts)):
            yield item
            if k == 1:  # two chunks are out: let them reach the client, then the link dies
                time.sleep(0.5)
                proxy.cut()
                time.sleep(2.0)

    monkeypatch.setattr(engine, "stream", stream_then_drop)
    import embody.perform as perform_mod

    record = tmp_path / "record.jsonl"
    real_rig = perform_mod._Rig

    class RecordingRig(real_rig):
        def __init__(self, spec, opts, *rest):
            opts.sim_record = record
            super().__init__(spec, opts, *rest)

    monkeypatch.setattr(perform_mod, "_Rig", RecordingRig)
    tel = tmp_path / "t.jsonl"
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", "op3", "--live",
                 "--server", f"http://127.0.0.1:{proxy.port}", "--telemetry", str(tel), *FAST])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "error: gesture stream from" in err and "lost after" in err and "the robot ramped to rest" in err
    ticks, summary = _telemetry(tel)
    assert summary["aborted"] is True
    # from the emulator's side: every servo's last goals move to rest in small steps, never a jump
    goals: dict[int, list[int]] = {}
    for c in (json.loads(x) for x in record.read_text().splitlines() if x.strip()):
        if c.get("item") == "Goal_Position":
            goals.setdefault(c["id"], []).append(c["value"])
    moved = 0
    for j in ROBOT.joints:
        codec = JointCodec(j.name, j.servo_id, table_for(j.model, 2.0), j.direction, j.zero_offset, j.lower,
                           j.upper)
        ticks_j = np.array(goals[j.servo_id])
        rest = codec.unclipped_ticks(j.rest)
        assert abs(ticks_j[-1] - rest) <= 1, f"{j.name}: last goal {ticks_j[-1]} is not rest {rest}"
        max_step = j.max_velocity / ROBOT.rate_hz / codec.table.rad_per_tick + 1
        assert np.abs(np.diff(ticks_j)).max(initial=0) <= max_step, f"{j.name}: a goal jumped"
        moved += int(np.abs(ticks_j[-1] - ticks_j[:-1]).max(initial=0) > 2)
    assert moved > 0  # some joint did move away from rest and came back


@pytest.mark.realtime  # live: the robot follows the server on the real clock
def test_live_chunk_failing_validation_is_not_streamed(setup, tmp_path, capsys):
    s = setup
    tel = tmp_path / "t.jsonl"
    strict = str(strict_robot(tmp_path))
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", strict, "--live",
                 "--server", s["server"].url, "--telemetry", str(tel), *FAST])
    err = capsys.readouterr().err
    assert code == 1, err
    # the first chunk's 18 frames less the 6 of look-ahead (the server's overlap) waiting for the next
    assert "error: frames 0..11 failed validation in MuJoCo; they were not streamed; the robot ramped" in err
    assert "tracking_max" in err and "Traceback" not in err
    ticks, summary = _telemetry(tel)
    assert summary["aborted"] is True
    # nothing of the motion went out: every goal sent lies on the ramp from the present pose to rest
    rest = np.clip(ROBOT.rest, ROBOT.lower, ROBOT.upper)
    goals = np.array([t["goal"] for t in ticks]).reshape(-1, len(ROBOT.joints))
    if len(goals):
        assert np.allclose(goals[-1], rest, atol=1e-3)
        steps = np.diff(goals, axis=0)
        assert ((steps >= -1e-9).all(axis=0) | (steps <= 1e-9).all(axis=0)).all(), "a goal left the ramp"


# ------------------------------------------------------------------ retarget playback (profile margins)
MARGIN_DEG = 40.0  # the toy motion comes within 31 deg of the shoulder-roll limits: the margin must bind


def _margin_robot(tmp_path):
    """op3.yaml whose `generated` profile plays half the motion and keeps 40 deg inside every limit."""
    import yaml

    from embody.robot import ROBOTS_DIR

    raw = yaml.safe_load((ROBOTS_DIR / "op3.yaml").read_text())
    raw["mjcf"] = str((ROBOTS_DIR / raw["mjcf"]).resolve())
    raw["retarget"]["profiles"]["generated"].update({"amplitude": 0.5, "joint_margin_deg": MARGIN_DEG})
    path = tmp_path / "op3_margins.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def _narrowed(spec):
    """The ranges the margin leaves, from the YAML's numbers: solved joints MARGIN_DEG inwards, then cut to
    the mapping's bounds; held joints keep theirs."""
    lower, upper = spec.lower.copy(), spec.upper.copy()
    m = np.radians(MARGIN_DEG)
    for j in spec.retarget["joints"]:
        i = spec.index(j)
        lower[i], upper[i] = lower[i] + m, upper[i] - m
    for j, (lo, hi) in spec.retarget["bounds"].items():
        i = spec.index(j)
        lower[i], upper[i] = max(lower[i], np.radians(lo)), min(upper[i], np.radians(hi))
    return lower, upper


def _inside_and_binding(y, spec):
    lo, hi = _narrowed(spec)
    assert (y >= lo - 1e-9).all() and (y <= hi + 1e-9).all(), "a frame left the narrowed range"
    # Binding within 1e-3 rad (0.06 deg): the plan (offline, and live with look-ahead) is an interior-point
    # QP (retarget/optimise.py), which presses against a bound from inside (0.017 deg measured) instead of
    # landing on it exactly.
    assert (np.isclose(y, lo, atol=1e-3) | np.isclose(y, hi, atol=1e-3)).any(), "the margin never bound"


def _halved(motion):
    from embody.motion import Motion

    out = Motion(motion.skeleton, motion.fps, motion.root_translation, motion.rotations.copy(),
                 motion.translations)
    out.rotations[:, 1:] *= 0.5
    return out


def test_offline_perform_plays_the_robots_generated_profile(setup, tmp_path):
    from embody.motion import load_motion
    from embody.perform import PerformOptions, perform
    from retarget import retarget_motion

    s = setup
    robot = _margin_robot(tmp_path)
    spec = load_robot(robot)
    paths = s["paths"]
    opts = PerformOptions(robot=str(robot), checkpoint=str(paths["calm"]), port=None, device="cpu",
                          audio_model=str(paths["audio_model"]), text_model=str(paths["text_model"]),
                          sample={"seed": 0, "sampler": "ddim", "steps": 3}, play_audio=False,
                          motion_out=tmp_path / "m.npz")  # fmt: skip
    res = perform(s["wav"], s["tsv"], opts)
    assert res.playback == {"profile": "generated", "amplitude": 0.5, "smoothing_hz": 4.0,
                            "joint_margin_deg": MARGIN_DEG, "collision_margin_m": 0.005}
    assert res.validation["passed"] is True  # validated on the real robot, not the narrowed one
    _inside_and_binding(res.trajectory.positions, spec)
    # exactly: the motion's non-root rotations halved, retargeted inside the margins
    motion = load_motion(tmp_path / "m.npz")
    ref, _ = retarget_motion(_halved(motion), spec, profile="generated", amplitude=1.0)
    assert np.array_equal(res.trajectory.positions, ref.positions)
    plain, _ = retarget_motion(motion, spec, profile="none")
    lo, hi = _narrowed(spec)
    assert ((plain.positions < lo - 1e-6) | (plain.positions > hi + 1e-6)).any()  # without it: outside


@pytest.mark.slow  # live: the server streams in real time, the robot follows on the real clock
@pytest.mark.realtime
def test_live_perform_retargets_each_chunk_with_the_profile(setup, tmp_path, capsys, monkeypatch):
    import retarget.online as online

    s = setup
    robot = _margin_robot(tmp_path)
    spec = load_robot(robot)
    pushed = []
    real_push = online.OnlineRetargeter.push

    def spy(self, chunk):
        out = real_push(self, chunk)
        pushed.append((self.prep.mapping, chunk, out))
        return out

    monkeypatch.setattr(online.OnlineRetargeter, "push", spy)
    tel, traj = tmp_path / "t.jsonl", tmp_path / "traj.npz"
    code = main(["perform", str(s["wav"]), "--transcript", str(s["tsv"]), "--robot", str(robot), "--live",
                 "--server", s["server"].url, "--telemetry", str(tel), "--trajectory-out", str(traj), *FAST])
    err = capsys.readouterr().err
    assert code == 0, err
    assert ("live: retargeting each chunk (profile generated: amplitude 0.5, smoothing 4 Hz, joints 40 deg "
            "inside their limits, collision margin 0.5 cm, causal smoothing lag 1.7 frames)") in err
    # the server's overlap (6 frames at 30 Hz) is the look-ahead, and its latency is said
    assert ("live: online retargeting: receding-horizon optimisation over 6 frames of look-ahead, added "
            "latency 200 ms") in err
    header = json.loads(tel.read_text().splitlines()[0])["header"]
    assert header["retarget_playback"]["profile"] == "generated"
    assert header["retarget_playback"]["joint_margin_deg"] == MARGIN_DEG
    with np.load(traj) as z:
        y = z["positions"]
    _inside_and_binding(y, spec)
    assert len(pushed) > 1 and all(m.amplitude == 0.5 and m.collision.margin == 0.005 for m, _, _ in pushed)
    # each chunk's rotations went in halved: a retargeter at amplitude 1 (with the same look-ahead, the
    # server's overlap) fed halved chunks agrees, and its flush() is the rest of what was streamed
    ref = online.OnlineRetargeter(spec, pushed[0][1].skeleton, profile="generated", amplitude=1.0,
                                  lookahead=s["engine"].overlap)
    for _, chunk, out in pushed:
        assert np.array_equal(real_push(ref, _halved(chunk)), out)
    assert np.array_equal(np.concatenate([*(out for _, _, out in pushed), ref.flush()]), y)


def test_perform_profile_none_plays_the_section_as_written(setup, tmp_path):
    from embody.perform import PerformOptions, perform

    s = setup
    spec = load_robot(_margin_robot(tmp_path))
    opts = PerformOptions(robot=str(spec.path), server=s["server"].url, port=None, play_audio=False,
                          sample={"seed": 0, "sampler": "ddim", "steps": 3}, profile="none", amplitude=0.8)
    res = perform(s["wav"], s["tsv"], opts)
    assert res.playback == {"profile": None, "amplitude": 0.8, "smoothing_hz": None, "joint_margin_deg": 0.0,
                            "collision_margin_m": 0.005}
