"""Rendering a replay offscreen: h264 mp4 at the trajectory's fps, speech muxed in, avatar drawn."""

from __future__ import annotations

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory
from sim import render
from sim.validate import validate

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def _gl_works() -> bool:
    import mujoco

    try:
        r = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16)
        r.close()
        return True
    except Exception:  # noqa: BLE001
        return False


pytestmark = pytest.mark.skipif(not _gl_works(), reason="no offscreen GL (install Mesa EGL or OSMesa)")


@pytest.fixture(scope="module")
def replay():
    spec = load_robot("op3")
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (12, 1))
    q[:, spec.index("l_sho_pitch")] += np.linspace(0, -0.5, 12)
    return validate(spec, Trajectory(spec.joint_names, q, 30.0)).replay


def _meta(path):
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    return meta, list(gen)


def test_frames_show_the_robot(replay):
    imgs = list(render.frames(replay, 160, 90))
    assert len(imgs) == replay.n_frames and imgs[0].shape == (90, 160, 3) and imgs[0].dtype == np.uint8
    assert imgs[0].std() > 10  # not a blank image
    assert not np.array_equal(imgs[0], imgs[-1])  # the arm moved


def test_video_is_h264_at_the_trajectory_fps(replay, tmp_path):
    out = render.render_video(replay, tmp_path / "v.mp4", width=160, height=90)
    meta, frames = _meta(out)
    assert meta["codec"] == "h264" and meta["size"] == (160, 90) and meta["fps"] == 30.0
    assert len(frames) == replay.n_frames
    assert "audio_codec" not in meta or not meta["audio_codec"]


def test_audio_is_muxed(replay, tmp_path, shared_file):
    wav = shared_file("genea2023", "welcome.wav")
    meta, _ = _meta(render.render_video(replay, tmp_path / "a.mp4", width=160, height=90, audio=wav))
    assert meta["audio_codec"] == "aac"


def test_avatar_is_drawn_beside_the_robot(replay, shared_file):
    bvh = shared_file("genea2023", "welcome.bvh")
    avatar = render.load_avatar(bvh, 30.0, replay.n_frames)
    assert avatar.starts.shape[0] == replay.n_frames
    plain = next(render.frames(replay, 320, 180))
    drawn = next(render.frames(replay, 320, 180, avatar))
    orange = (drawn[..., 0].astype(int) - drawn[..., 2] > 60).sum()
    assert orange > 100 and (plain[..., 0].astype(int) - plain[..., 2] > 60).sum() < orange / 10


def test_cli_render_with_audio(tmp_path, capsys, shared_file):
    spec = load_robot("poppy_torso")
    traj = save_trajectory(Trajectory(spec.joint_names, np.tile(spec.rest, (8, 1)), 30.0), tmp_path / "t.npz")
    wav = shared_file("genea2023", "welcome.wav")
    out = tmp_path / "p.mp4"
    assert main(["validate", str(traj), "--robot", "poppy_torso", "--render", str(out), "--audio", str(wav),
                 "--size", "160x90"]) == 0
    assert f"video: {out}" in capsys.readouterr().out
    assert _meta(out)[0]["audio_codec"] == "aac"


def test_cli_view_without_display_exits_2(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    spec = load_robot("poppy_torso")
    traj = save_trajectory(Trajectory(spec.joint_names, np.tile(spec.rest, (4, 1)), 30.0), tmp_path / "t.npz")
    assert main(["validate", str(traj), "--robot", "poppy_torso", "--view"]) == 2
    assert "--view needs a display" in capsys.readouterr().err


def test_cli_bad_size_exits_2(tmp_path, capsys):
    spec = load_robot("poppy_torso")
    traj = save_trajectory(Trajectory(spec.joint_names, np.tile(spec.rest, (4, 1)), 30.0), tmp_path / "t.npz")
    assert main(["validate", str(traj), "--robot", "poppy_torso", "--render", "x.mp4", "--size", "big"]) == 2
    assert "expected WxH" in capsys.readouterr().err


# ------------------------------------------------------------- bad --audio: one error line, no mp4
def _bad_audio(kind: str, tmp_path, shared_file):
    import soundfile as sf

    if kind == "bvh":
        return shared_file("genea2023", "welcome.bvh"), "not a readable audio file"
    path = tmp_path / f"{kind}.wav"
    if kind == "empty":
        sf.write(str(path), np.zeros(0, np.float32), 16000, "PCM_16")
        return path, "the audio file holds no samples"
    full = tmp_path / "full.wav"
    sf.write(str(full), np.full(16000, 0.1, np.float32), 16000, "PCM_16")
    data = full.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # the header still promises a second of samples
    return path, "truncated audio file"


@pytest.mark.parametrize("kind", ["empty", "truncated", "bvh"])
def test_cli_bad_audio_is_one_error_line_and_no_mp4(tmp_path, capsys, kind, shared_file):
    spec = load_robot("poppy_torso")
    q = np.tile(spec.rest, (40, 1))
    traj = save_trajectory(Trajectory(spec.joint_names, q, 30.0), tmp_path / "t.npz")
    audio, why = _bad_audio(kind, tmp_path, shared_file)
    out = tmp_path / "x.mp4"
    assert main(["validate", str(traj), "--robot", "poppy_torso", "--render", str(out), "--audio", str(audio),
                 "--size", "160x90"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [lines[0]] and lines[0].startswith(f"error: {audio}: {why}"), captured.err
    assert "Traceback" not in captured.err and not out.exists()


def test_a_render_that_fails_half_way_leaves_no_mp4(replay, tmp_path, monkeypatch):
    def broken(*a, **k):
        yield np.zeros((90, 160, 3), np.uint8)
        raise render.RenderError("GL went away")

    monkeypatch.setattr(render, "frames", broken)
    out = tmp_path / "half.mp4"
    with pytest.raises(render.RenderError, match="GL went away"):
        render.render_video(replay, out, width=160, height=90)
    assert not out.exists()


# ------------------------------------------------------------------- the video: strip, size, streams
def _speech(tmp_path, seconds: float = 1.0):
    import soundfile as sf

    t = np.arange(int(16000 * seconds)) / 16000
    wav = tmp_path / "speech.wav"
    sf.write(str(wav), (0.3 * np.sin(2 * np.pi * 220 * t) * (t % 0.5 < 0.3)).astype(np.float32), 16000)
    return wav


def test_video_has_the_size_duration_and_streams_asked_for(replay, tmp_path):
    from media import probe

    out = render.render_video(replay, tmp_path / "s.mp4", width=320, height=180, audio=_speech(tmp_path),
                              words=[(0.0, 0.2, "hello"), (0.2, 0.4, "robot")], caption=["a caption"])
    p = probe(out)
    assert (p.video_codec, p.width, p.height, p.fps, p.audio_codec) == ("h264", 320, 180, 30.0, "aac")
    assert abs(p.duration_s - replay.n_frames / 30.0) < 0.1  # -shortest: the video's length, not the wav's


def test_strip_moves_its_playhead_and_shows_the_word(tmp_path):
    from sim.overlay import Strip, load_speech

    speech = load_speech(_speech(tmp_path), [(0.1, 0.3, "hello")])
    strip = Strip(640, 128, 1.0, speech, ["validation PASSED"])
    early, mid, late = strip.frame(0.0), strip.frame(0.2), strip.frame(0.8)
    assert early.shape == (128, 640, 3) and early.dtype == np.uint8
    assert strip.word_at(0.2).text == "hello" and strip.word_at(0.5) is None
    played = lambda img: int((img[..., 2] > 200).sum())  # noqa: E731  (the played waveform is light blue)
    assert played(early) < played(mid) < played(late)
    word_rows = slice(strip.word_y, strip.word_y + 24)
    assert not np.array_equal(mid[word_rows], late[word_rows])  # "hello" drawn at 0.2 s, gone at 0.8 s
    assert early[-30:].std() > 5  # the caption


def test_video_frame_has_no_black_band(replay, tmp_path):
    img = render.still(replay, 0, 320, 144, look="primitives")
    rows_black = (img.max(axis=2) < 30).mean(axis=1)
    assert rows_black.max() < 0.5, "a band of black rows (no sky, or an unlit floor)"


def test_overlay_draws_the_skeleton_on_the_robot(replay, shared_file):
    bvh = shared_file("genea2023", "welcome.bvh")
    avatar = render.load_avatar(bvh, 30.0, replay.n_frames)
    beside = next(render.frames(replay, 320, 180, avatar, look="primitives"))
    over = next(render.frames(replay, 320, 180, avatar, look="primitives", overlay=True))
    def orange_centre(img):  # mean column of the skeleton's pixels
        cols = np.flatnonzero(((img[..., 0].astype(int) - img[..., 2]) > 60).any(axis=0))
        assert len(cols)
        return float(cols.mean())

    # beside: off to one side of a camera framing both; over the robot: in the middle of the frame
    assert abs(orange_centre(over) - 160) < 30 < abs(orange_centre(beside) - 160)


def test_bad_look_exits_2(tmp_path, capsys):
    spec = load_robot("poppy_torso")
    traj = save_trajectory(Trajectory(spec.joint_names, np.tile(spec.rest, (4, 1)), 30.0), tmp_path / "t.npz")
    assert main(["validate", str(traj), "--robot", "poppy_torso", "--render", str(tmp_path / "x.mp4"),
                 "--look", "meshes", "--size", "160x90"]) == 2
    assert "no visual meshes installed for this robot" in capsys.readouterr().err
    assert not (tmp_path / "x.mp4").exists()
