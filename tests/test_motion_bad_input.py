"""Every bad motion input is one ``MotionFormatError`` line naming file, line/frame and expectation,
and the CLI turns it into one ``error:`` line with exit code 2 (never a traceback)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import test_motion_samples as S
from conftest import shared_path
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from embody.cli import main
from embody.errors import EmbodyError
from embody.motion import MotionFormatError, load_motion, read_bvh


def good() -> str:
    return S.bvh_text(S.frames(4))


def lines_of(text: str) -> list[str]:
    return text.splitlines()


def replace_line(text: str, index: int, new: str) -> str:
    lines = lines_of(text)
    lines[index] = new
    return "\n".join(lines) + "\n"


FIRST_FRAME = len(lines_of(S.HIERARCHY)) + 3  # 0-based index of frame 0's line


def _bad_cases():
    g = good()
    lines = lines_of(g)
    n_motion = lines.index("MOTION")
    return {
        # name: (file text or bytes, suffix, substrings the message must contain)
        "truncated-in-hierarchy": (
            "\n".join(lines[:12]) + "\n",
            ".bvh",
            ["line 12", "ends inside the HIERARCHY"],
        ),
        "truncated-no-motion": (
            "\n".join(lines[:n_motion]) + "\n",
            ".bvh",
            ["no MOTION section", "expected"],
        ),
        "truncated-frames": ("\n".join(lines[: FIRST_FRAME + 2]) + "\n", ".bvh", ["truncated", "expected 4"]),
        "truncated-mid-line": (
            g[: g.rindex(" ", 0, len(g) - 20)] + "\n",
            ".bvh",
            [f"line {FIRST_FRAME + 4}", "frame 3", f"expected {S.N_CHANNELS}"],
        ),
        "wrong-value-count": (
            replace_line(g, FIRST_FRAME + 1, " ".join(["1.0"] * (S.N_CHANNELS + 1))),
            ".bvh",
            [f"line {FIRST_FRAME + 2}", "frame 1", f"{S.N_CHANNELS + 1} values", f"expected {S.N_CHANNELS}"],
        ),
        "nan": (
            replace_line(g, FIRST_FRAME + 2, " ".join(["nan"] + ["0"] * (S.N_CHANNELS - 1))),
            ".bvh",
            [f"line {FIRST_FRAME + 3} (frame 2)", "value 1", "expected finite"],
        ),
        "inf": (
            replace_line(g, FIRST_FRAME, " ".join(["0"] * 7 + ["inf"] + ["0"] * (S.N_CHANNELS - 8))),
            ".bvh",
            ["frame 0", "value 8", "expected finite"],
        ),
        "non-number": (
            replace_line(g, FIRST_FRAME + 3, " ".join(["0"] * 5 + ["abc"] + ["0"] * (S.N_CHANNELS - 6))),
            ".bvh",
            ["frame 3", "'abc'", "expected a number"],
        ),
        "unknown-channel": (
            g.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 3 Xrotation Yrotation Wrotation"),
            ".bvh",
            ["line 13", "unknown channel 'Wrotation'", "Head", "expected one of"],
        ),
        "joint-without-channels": (
            g.replace("\t\t\tCHANNELS 3 Xrotation Yrotation Zrotation\n", ""),
            ".bvh",
            ["line 10", "joint 'Head' has no channels", "expected a CHANNELS line"],
        ),
        "channels-zero": (
            g.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 0"),
            ".bvh",
            ["line 13", "CHANNELS 0", "Head", "expected 3 or 6"],
        ),
        "zero-frames": (
            S.HIERARCHY + "MOTION\nFrames: 0\nFrame Time: 0.033333\n",
            ".bvh",
            ["Frames: 0", "expected at least one"],
        ),
        "more-frames-than-declared": (
            g + " ".join(["0"] * S.N_CHANNELS) + "\n",
            ".bvh",
            ["more frame lines than the 4"],
        ),
        "bad-frame-time": (
            g.replace("Frame Time: 0.033333", "Frame Time: -1"),
            ".bvh",
            ["Frame Time", "positive"],
        ),
        "bad-offset": (
            g.replace("OFFSET 0.0 20.0 0.0", "OFFSET 0.0 x 0.0"),
            ".bvh",
            ["line 8", "'x'", "OFFSET number"],
        ),
        "not-bvh-text": ("just some text\n", ".bvh", ["line 1", "expected 'HIERARCHY'"]),
        "empty": ("", ".bvh", ["line 1", "empty file"]),
        "binary": (bytes(range(256)) * 10, ".bvh", ["line 1", "binary data"]),
        "not-utf8": (g.replace("Spine", "Sp\xefne").encode("latin-1"), ".bvh", ["line 6", "not UTF-8"]),
        "wav-named-bvh": (b"RIFF\x24\x00\x00\x00WAVEfmt " + bytes(40), ".bvh", ["WAV", "not a BVH"]),
        "wav-suffix": (
            b"RIFF\x24\x00\x00\x00WAVEfmt " + bytes(40),
            ".wav",
            ["'.wav'", "expected a .bvh or motion .npz"],
        ),
        "npz-garbage": (
            b"PK\x03\x04 not really a zip",
            ".npz",
            ["not a readable .npz", "expected a motion .npz"],
        ),
    }


BAD = _bad_cases()


def write_case(tmp_path, name):
    content, suffix, _ = BAD[name]
    path = tmp_path / f"{name}{suffix}"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_raises_motion_format_error_naming_file_place_and_expectation(tmp_path, name):
    path = write_case(tmp_path, name)
    with pytest.raises(MotionFormatError) as info:
        load_motion(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg
    for part in BAD[name][2]:
        assert part in msg, (part, msg)
    assert isinstance(info.value, EmbodyError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("name", sorted(BAD))
@pytest.mark.parametrize("command", ["info", "convert", "fk"])
def test_cli_bad_input_is_one_error_line_exit_2(tmp_path, capsys, name, command):
    path = write_case(tmp_path, name)
    argv = {
        "info": ["info", str(path)],
        "convert": ["convert", str(path), str(tmp_path / "out.npz")],
        "fk": ["fk", str(path), "-o", str(tmp_path / "fk.npz")],
    }[command]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and str(path) in err[0], err
    assert not (tmp_path / "out.npz").exists() and not (tmp_path / "fk.npz").exists()


def test_cli_subprocess_no_traceback(tmp_path):
    path = write_case(tmp_path, "nan")
    proc = subprocess.run(
        [sys.executable, "-m", "embody", "info", "--json", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in proc.stderr


def test_missing_file_is_exit_2(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nope.bvh")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_real_wav_passed_as_motion(capsys):
    wav = shared_path("genea2023", "welcome.wav")
    with pytest.raises(MotionFormatError, match="expected a .bvh or motion .npz"):
        load_motion(wav)
    assert main(["info", str(wav)]) == 2
    assert "welcome.wav" in capsys.readouterr().err


def test_mp3_renamed_bvh_is_not_text(tmp_path):
    mp3 = shared_path("speech", "beat_mp3_named_as.wav")
    path = tmp_path / "x.bvh"
    path.write_bytes(mp3.read_bytes()[:4096])
    with pytest.raises(MotionFormatError, match=r"x\.bvh: line 1"):
        read_bvh(path)


def test_trajectory_npz_is_not_a_motion(tmp_path):
    path = tmp_path / "traj.npz"
    np.savez(path, names=np.array(["a"]), positions=np.zeros((3, 1)), fps=30.0)
    with pytest.raises(MotionFormatError, match="trajectory"):
        load_motion(path)


def test_motion_npz_with_nan_is_refused(tmp_path):
    from embody.motion import save_motion

    motion = read_bvh(S.write(tmp_path / "a.bvh", good()))
    motion.rotations[2, 1, 0] = np.nan
    save_motion(motion, tmp_path / "m.npz")
    with pytest.raises(MotionFormatError, match=r"m\.npz: frame 2: non-finite rotations"):
        load_motion(tmp_path / "m.npz")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.integers(0, 10_000),
    st.integers(0, 40),
    st.sampled_from(
        ["", "x", "{", "}", "JOINT", "End Site", "nan", "\n", "CHANNELS 2", "1e999", "\x00", "-"]
    ),
)
def test_any_corruption_is_read_or_refused_cleanly(tmp_path, where, length, insert):
    """Cut, splice or truncate a good file anywhere: either it still reads, or one MotionFormatError."""
    text = good()
    where %= len(text)
    path = tmp_path / "fuzz.bvh"
    path.write_text(text[:where] + insert + text[where + length :])
    try:
        read_bvh(path)
    except MotionFormatError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
