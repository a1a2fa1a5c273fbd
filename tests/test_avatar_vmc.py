"""The VMC sink on the streamer's loop: a loopback receiver rebuilds the pose from what arrived.

Frames go out through ``embody.stream.Streamer`` (no second scheduling loop), are received by a
plain UDP socket parsed with python-osc, and the avatar pose is rebuilt from the messages alone: the
bones' Unity-frame forward kinematics must reproduce the human clip's bone directions.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import numpy as np
import pytest
from conftest import shared_path

from embody.avatar.errors import AvatarTargetError
from embody.avatar.handedness import MIRROR
from embody.avatar.mouth import mouth_track
from embody.avatar.receiver import VMCRecorder
from embody.avatar.streaming import stream_avatars
from embody.avatar.vmc import VMCSink, parse_target
from embody.avatar.vrm import VRM_PARENT, retarget_vrm, rig_forward_kinematics, unity_bone_name
from embody.cli import main
from embody.motion import forward_kinematics, read_bvh

SPEED = 2.0  # play twice as fast as real time: 45 frames in 0.75 s
N = 45


@pytest.fixture(scope="module")
def clip():
    motion = read_bvh(shared_path("genea2023", "welcome.bvh")).slice(60, 60 + N)
    return motion, retarget_vrm(motion)


def _angle_deg(u, v):
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0)))


def _read_telemetry(path):
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    return lines[0]["header"], [x for x in lines if "tick" in x], lines[-1]["summary"]


def _rebuild(frames):
    """Unity-frame FK of the avatar from received messages only: names, local positions, rotations."""
    names = list(frames[0].bones)
    vrm = {unity_bone_name(b): b for b in VRM_PARENT}
    parents = []
    for n in names:
        p = VRM_PARENT[vrm[n]]
        while p is not None and unity_bone_name(p) not in frames[0].bones:
            p = VRM_PARENT[p]
        parents.append(-1 if p is None else names.index(unity_bone_name(p)))
    offsets = np.array([frames[0].bones[n][0] for n in names])
    quats = np.array([[f.bones[n][1] for n in names] for f in frames])
    hips = np.array([f.root[0] + f.bones["Hips"][0] for f in frames])
    pos, _ = rig_forward_kinematics(np.array(parents), offsets, quats, hips)
    return {n: pos[:, i] for i, n in enumerate(names)}


SEGMENTS = [  # Unity bone -> the bone that starts where it ends; the human joints at both ends
    ("LeftUpperArm", "LeftLowerArm", "b_l_arm", "b_l_forearm"),
    ("LeftLowerArm", "LeftHand", "b_l_forearm", "b_l_wrist"),
    ("RightUpperArm", "RightLowerArm", "b_r_arm", "b_r_forearm"),
    ("RightLowerArm", "RightHand", "b_r_forearm", "b_r_wrist"),
    ("Spine", "Chest", "b_spine0", "b_spine2"),
    ("Chest", "UpperChest", "b_spine2", "b_spine3"),
    ("UpperChest", "Neck", "b_spine3", "b_neck0"),
    ("Neck", "Head", "b_neck0", "b_head"),
    ("LeftUpperLeg", "LeftLowerLeg", "b_l_upleg", "b_l_leg"),
]


def test_streamed_pose_rebuilt_from_vmc_matches_the_human_clip(clip, tmp_path):
    motion, anim = clip
    rate = motion.fps * SPEED
    audio = shared_path("genea2023", "welcome.wav")
    mouth = mouth_track(audio, motion.fps)
    # The clip starts at frame 60 of the file: shift the mouth track the same way.
    mouth = type(mouth)(mouth.values[60:], mouth.fps)
    tel_path = tmp_path / "tel.jsonl"
    with VMCRecorder() as rec:
        sink = VMCSink(anim, "127.0.0.1", rec.port, mouth=mouth)
        summary = stream_avatars([sink], anim.n_frames, rate, telemetry=tel_path)
        assert rec.wait_for(summary.ticks, timeout=5.0)
    frames = rec.frames
    header, ticks, summ = _read_telemetry(tel_path)
    # Every telemetry tick is one bundle, received whole, in order.
    assert summ["ticks"] == len(ticks) == len(frames) == sink.stats.sent
    assert summary.ticks + summ["missed_deadlines"] >= N
    for f in frames:
        assert f.addresses[0] == "/VMC/Ext/Root/Pos" and f.addresses[-2:] == ["/VMC/Ext/OK", "/VMC/Ext/T"]
        assert len(f.bones) == len(anim.bones) and f.ok == (1, 3, 0, 1)
        assert f.bones["Hips"][0][0] == 0.0 and f.bones["Hips"][0][2] == 0.0  # the root carries travel
        assert "A" in f.blends and f.applied and 0.0 <= f.blends["A"] <= 1.0
    # Timing: /VMC/Ext/T is the telemetry's schedule on the shared clock (t_sched - frame 0's instant),
    # one frame per period of the stream rate.
    t0 = ticks[0]["t_sched"] - ticks[0]["tick"] / rate
    t_tel = np.array([x["t_sched"] - t0 for x in ticks])
    t_vmc = np.array([f.t for f in frames])
    np.testing.assert_allclose(t_vmc, t_tel, atol=1e-5)
    np.testing.assert_allclose(np.diff(t_vmc), np.diff([x["tick"] for x in ticks]) / rate, atol=1e-5)
    assert header["rate_hz"] == rate
    # The pose: rebuilt in Unity's frame from the messages, compared with the human's (mirrored).
    index = np.array([x["tick"] for x in ticks])
    rig = _rebuild(frames)
    P, _ = forward_kinematics(motion)
    P = P[index] * MIRROR
    sk = motion.skeleton
    worst = {}
    for bone, child, a, b in SEGMENTS:
        worst[bone] = float(_angle_deg(rig[child] - rig[bone], P[:, sk.index(b)] - P[:, sk.index(a)]).max())
    assert max(worst.values()) < 2.0, worst
    # Left stays left: the avatar's left hand is on its left (-X in Unity, the avatar facing +Z).
    left = rig["LeftHand"] - rig["Hips"]
    right = rig["RightHand"] - rig["Hips"]
    assert np.mean(left[:, 0] < right[:, 0]) == 1.0
    human_left = P[:, sk.index("b_l_wrist")] - P[:, sk.index("b_root")]
    np.testing.assert_allclose(np.sign(left[:, 0]), np.sign(human_left[:, 0]))
    # The mouth follows the audio frame by frame.
    np.testing.assert_allclose([f.blends["A"] for f in frames], mouth.values[index], atol=1e-6)


def test_head_orientation_survives_the_wire(clip):
    motion, anim = clip
    from scipy.spatial.transform import Rotation

    with VMCRecorder() as rec:
        sink = VMCSink(anim, "127.0.0.1", rec.port)
        sink.open()
        for k in range(0, anim.n_frames, 5):
            sink.send(k, k / motion.fps)
        sink.close()
        assert rec.wait_for(len(range(0, anim.n_frames, 5)))
    names = ["Hips", "Spine", "Chest", "UpperChest", "Neck", "Head"]
    P, _ = forward_kinematics(motion)
    sk = motion.skeleton
    h = anim.index("head")
    for f, k in zip(rec.frames, range(0, anim.n_frames, 5), strict=True):
        world = Rotation.identity()
        for n in names:
            world = world * Rotation.from_quat(f.bones[n][1])
        top = world.apply(anim.tpose_directions[h] * MIRROR)
        human = (P[k, sk.index("b_head_null")] - P[k, sk.index("b_head")]) * MIRROR
        assert _angle_deg(top, human) < 2.0


def test_fast_bundle_is_byte_for_byte_what_python_osc_builds(clip):
    motion, anim = clip
    mouth = mouth_track(shared_path("genea2023", "welcome.wav"), motion.fps)
    for m in (None, mouth):
        sink = VMCSink(anim, "127.0.0.1", 39539, mouth=m)
        for k, t in ((0, 0.0), (7, 1.2345678), (N - 1, 1e4 / 3), (N + 5, -2.5)):
            k = min(k, N - 1)
            assert sink.bundle(k, t) == sink.reference_bundle(k, t)


def test_vanished_receiver_does_not_stall_the_stream(clip, tmp_path, free_udp_port):
    """Nothing listens: the kernel's ECONNREFUSED is counted, never waited on; every tick still runs."""
    _, anim = clip
    sink = VMCSink(anim, "127.0.0.1", free_udp_port())
    summary = stream_avatars([sink], 20, 60.0)
    st = sink.stats
    # Ticks skipped because this shared machine fell a period behind count as missed deadlines too.
    assert 20 - summary.missed_deadlines <= summary.ticks <= 20 and not summary.aborted
    assert st.refused > 0 and st.sent + st.refused + st.dropped + st.errors == summary.ticks


def test_receiver_that_goes_away_midstream(clip):
    _, anim = clip
    rec = VMCRecorder().start()
    sink = VMCSink(anim, "127.0.0.1", rec.port)
    sink.open()
    for k in range(5):
        assert sink.send(k, k / 30)
    assert rec.wait_for(5)
    rec.stop()
    results = [sink.send(k, k / 30) for k in range(5, 15)]
    sink.close()
    assert not all(results) and sink.stats.refused >= 1 and sink.stats.sent + sink.stats.refused == 15


def test_unresolvable_host_is_a_clear_error(clip):
    _, anim = clip
    with pytest.raises(AvatarTargetError, match="no-such-host.invalid.*cannot resolve host") as info:
        VMCSink(anim, "no-such-host.invalid", 39539).open()
    assert info.value.exit_code == 2


def test_local_port_in_use_is_a_clear_error(clip):
    _, anim = clip
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("0.0.0.0", 0))
    try:
        port = busy.getsockname()[1]
        with pytest.raises(AvatarTargetError, match=f"local VMC port {port} is already in use"):
            VMCSink(anim, "127.0.0.1", 39539, bind_port=port).open()
    finally:
        busy.close()


@pytest.mark.parametrize(
    "text, expected",
    [
        ("127.0.0.1:39540", ("127.0.0.1", 39540)),
        ("localhost", ("localhost", 39539)),
        (":40000", ("127.0.0.1", 40000)),
        ("[::1]:39541", ("::1", 39541)),
    ],
)
def test_parse_target(text, expected):
    assert parse_target(text) == expected


@pytest.mark.parametrize("text, message", [("host:0", "out of range"), ("host:port", "not a number")])
def test_parse_target_refuses_bad_ports(text, message):
    with pytest.raises(AvatarTargetError, match=message):
        parse_target(text)


# ------------------------------------------------------------------------------------------- CLI
def test_cli_streams_a_clip_with_mouth_to_a_receiver(tmp_path, capsys):
    bvh = shared_path("genea2023", "text2motion_happy.bvh")
    tel = tmp_path / "t.jsonl"
    with VMCRecorder() as rec:
        wav = shared_path("genea2023", "welcome.wav")
        code = main(
            ["avatar", str(bvh), "--port", str(rec.port), "--speed", "8", "--telemetry", str(tel)]
            + ["--audio", str(wav), "--mouth-blend", "aa"]
        )
        _, ticks, summ = _read_telemetry(tel)
        assert rec.wait_for(len(ticks))
    assert code == 0
    assert len(rec.frames) == len(ticks) == summ["ticks"]
    assert all(set(f.blends) == {"aa"} for f in rec.frames)
    assert 326 - summ["missed_deadlines"] <= summ["ticks"] <= 326
    err = capsys.readouterr().err
    assert "mapping twh" in err and f"{len(ticks)} bundles sent" in err


def test_cli_bad_host_exits_2_with_one_error_line_and_no_traceback():
    bvh = str(shared_path("genea2023", "text2motion_happy.bvh"))
    proc = subprocess.run(
        [sys.executable, "-m", "embody", "avatar", bvh, "--host", "no-such-host.invalid"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: VMC target no-such-host.invalid:39539")
    assert "cannot resolve host 'no-such-host.invalid'" in lines[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--port", "70000"], "port 70000 is out of range"),
        (["--port", "vmc"], "port 'vmc' is not a number"),
        (["--bind-port", "BUSY"], "is already in use"),
        (["--speed", "0"], "--speed must be a positive number"),
        (["--rate", "nan"], "--rate must be a positive number"),
        (["--audio", "MOTION"], "cannot read as audio"),
        (["--skeleton", "zeggs"], "is not in the skeleton (root 'body_world'"),
        (["--skeleton", "nao"], "no VRM mapping named 'nao'"),
        (["--play-audio"], "--play-audio needs --audio WAV"),
        (["--omit", "hips"], "cannot omit 'hips'"),
    ],
)
def test_cli_bad_targets_and_inputs_exit_2_with_one_line(args, message, capsys):
    bvh = str(shared_path("genea2023", "text2motion_happy.bvh"))
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("0.0.0.0", 0))
    try:
        args = [bvh if a == "MOTION" else str(busy.getsockname()[1]) if a == "BUSY" else a for a in args]
        code = main(["avatar", bvh, *args])
    finally:
        busy.close()
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], err


def test_cli_missing_motion_file_exits_2(tmp_path, capsys):
    assert main(["avatar", str(tmp_path / "none.bvh")]) == 2
    assert "none.bvh" in capsys.readouterr().err


def test_synthetic_clip_round_trip_without_shared_data():
    """The project's own TWH-layout skeleton, arms and head waving: the same rebuild through the
    streamer, so the round trip is checked on a fresh machine without the third-party samples."""
    from embody.data.synthetic_skeleton import skeleton
    from embody.motion import Motion

    sk = skeleton()
    T = 30
    t = np.arange(T) / 30.0
    rot = np.zeros((T, sk.n_joints, 3))
    for name, axis, amp in [
        ("b_l_arm", 2, -1.2),
        ("b_r_arm", 0, 0.8),
        ("b_l_forearm", 1, 1.0),
        ("b_r_arm_twist", 0, 0.9),
        ("b_spine2", 1, 0.3),
        ("b_neck0", 0, 0.4),
    ]:
        rot[:, sk.index(name), axis] = amp * np.sin(2 * np.pi * 0.7 * t + axis)
    motion = Motion(sk, 30.0, np.tile(sk.offsets[0], (T, 1)), rot)
    anim = retarget_vrm(motion)
    with VMCRecorder() as rec:
        summary = stream_avatars([VMCSink(anim, "127.0.0.1", rec.port)], T, 120.0)
        assert rec.wait_for(summary.ticks)
    frames = rec.frames
    index = np.array([round(f.t * 120.0) for f in frames])
    rig = _rebuild(frames)
    P, _ = forward_kinematics(motion)
    P = P[index] * MIRROR
    for bone, child, a, b in SEGMENTS:
        assert _angle_deg(rig[child] - rig[bone], P[:, sk.index(b)] - P[:, sk.index(a)]).max() < 2.0, bone


def test_cli_play_audio_without_sounddevice_is_a_clear_error(capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_sounddevice(name, *args, **kwargs):
        if name == "sounddevice":
            raise ImportError("no sounddevice")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_sounddevice)
    bvh = str(shared_path("genea2023", "welcome.bvh"))
    code = main(["avatar", bvh, "--audio", bvh.replace(".bvh", ".wav"), "--play-audio"])
    assert code == 2 and "needs the sounddevice package" in capsys.readouterr().err


def test_cli_streams_a_motion_npz(tmp_path, capsys):
    """A motion .npz (what `embody convert` writes) on the project's own skeleton, no shared data."""
    from embody.data.synthetic_skeleton import skeleton
    from embody.motion import Motion, save_motion

    sk = skeleton()
    rot = np.zeros((20, sk.n_joints, 3))
    rot[:, sk.index("b_l_arm"), 2] = np.linspace(0.0, -1.2, 20)
    path = tmp_path / "wave.npz"
    save_motion(Motion(sk, 30.0, np.tile(sk.offsets[0], (20, 1)), rot), path)
    with VMCRecorder() as rec:
        args = ["--port", str(rec.port), "--speed", "4", "--omit", "upperChest"]
        assert main(["avatar", str(path), *args]) == 0
        assert rec.wait_for(1)
    err = capsys.readouterr().err
    assert "20 frames" in err and "mapping twh" in err
    assert len(rec.frames[-1].bones) == 49 and "UpperChest" not in rec.frames[-1].bones


@pytest.mark.realtime  # a signal mid-stream
def test_cli_sigint_stops_the_stream_with_exit_1():
    import signal
    import time

    bvh = str(shared_path("genea2023", "twh_sample1.bvh"))  # 25 s: still streaming when interrupted
    with VMCRecorder() as rec:
        proc = subprocess.Popen(
            [sys.executable, "-m", "embody", "avatar", bvh, "--port", str(rec.port)],
            stderr=subprocess.PIPE,
            text=True,
        )
        assert rec.wait_for(3, timeout=60.0), "no frames arrived"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        time.sleep(0.1)
        n = len(rec.frames)
    assert proc.returncode == 1, err
    assert "error: SIGINT received" in err and "Traceback" not in err
    assert 3 <= n < 759
