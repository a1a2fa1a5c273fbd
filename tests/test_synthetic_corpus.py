"""The synthetic co-speech corpus: skeleton layout, gesture timing, determinism, GENEA layout."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import shared_path

from embody.data import synthetic_gestures as sg
from embody.data.synthetic import motion_for_words
from embody.data.synthetic_skeleton import skeleton
from embody.motion import forward_kinematics, read_bvh

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng not installed")
SR = 16000


def _speech(words, duration):
    """A synthetic 'audio' track: noise bursts inside the words, silence elsewhere."""
    audio = np.zeros(int(duration * SR), dtype=np.float32)
    rng = np.random.default_rng(0)
    for w in words:
        a, b = int(w.start * SR), int(w.end * SR)
        audio[a:b] = 0.2 * rng.standard_normal(b - a)
    return audio


def _wrist_speed(motion, side):
    pos, _ = forward_kinematics(motion)
    w = pos[:, motion.skeleton.index(f"b_{side[0]}_wrist")]
    return np.linalg.norm(np.diff(w, axis=0), axis=1) * motion.fps


def test_skeleton_has_the_twh_layout(shared_file):
    sk = skeleton()
    assert sk.n_joints == 83 and len(sk.end_sites) == 27
    twh = read_bvh(shared_path("genea2023", "twh_sample1.bvh")).skeleton
    assert sk.names == twh.names
    np.testing.assert_array_equal(sk.parents, twh.parents)
    assert sk.channels == twh.channels


def test_t_pose_rest_is_a_plausible_adult():
    sk = skeleton()
    m = motion_for_words([], np.zeros(SR), SR, 0.1, seed=0)
    rest = sk.rest_positions()
    head, lw, rw = (rest[sk.index(n)] for n in ("b_head", "b_l_wrist", "b_r_wrist"))
    assert 1.45 < head[1] < 1.7
    assert lw[0] > 0.5 and rw[0] < -0.5  # left along +X in the T-pose
    assert m.n_frames == 3


def test_gestures_follow_the_words_and_sides():
    words = [
        sg.Word(1.0, 1.4, "Look"),
        sg.Word(1.5, 1.9, "over"),
        sg.Word(2.0, 2.5, "there"),
        sg.Word(4.0, 4.5, "huge"),
        sg.Word(6.0, 6.4, "wonderful"),
        sg.Word(6.5, 7.0, "important"),
    ]
    motion = motion_for_words(words, _speech(words, 9.0), SR, 9.0, seed=3)
    pos, _ = forward_kinematics(motion)
    sk = motion.skeleton
    lw, rw = pos[:, sk.index("b_l_wrist")], pos[:, sk.index("b_r_wrist")]
    f = lambda s: int(s * motion.fps)  # noqa: E731
    # "huge": both hands spread wide, left hand on the left (+X), right on the right
    spread = lw[f(4.3), 0] - rw[f(4.3), 0]
    assert spread > lw[f(0.5), 0] - rw[f(0.5), 0] + 0.25
    assert lw[f(4.3), 0] > 0.3 and rw[f(4.3), 0] < -0.3
    # the arms move more while speaking than during the silence before and after
    speed = _wrist_speed(motion, "left") + _wrist_speed(motion, "right")
    talking = speed[f(0.8) : f(7.2)].mean()
    silent = np.concatenate([speed[: f(0.5)], speed[f(8.0) :]]).mean()
    assert talking > 4 * silent


def test_same_seed_same_motion_other_seed_other_motion():
    words = [sg.Word(0.5, 1.0, "small"), sg.Word(1.2, 1.8, "beautiful")]
    audio = _speech(words, 3.0)
    a = motion_for_words(words, audio, SR, 3.0, seed=7)
    b = motion_for_words(words, audio, SR, 3.0, seed=7)
    c = motion_for_words(words, audio, SR, 3.0, seed=8)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert not np.allclose(a.rotations, c.rotations)


@needs_espeak
def test_corpus_is_a_readable_genea_layout(tmp_path):
    from embody.data.genea2023 import scan_dataset
    from embody.data.synthetic import make_corpus

    make_corpus(tmp_path, {"trn": 1, "val": 1}, seed=5, turns=2)
    scans = scan_dataset(tmp_path)
    takes = [t for s in scans for t in s.takes]
    assert len(takes) == 2
    take = takes[0]
    motion = read_bvh(take.main.bvh)
    import soundfile as sf

    info = sf.info(take.main.wav)
    assert abs(motion.duration_s - info.duration) < 2 / motion.fps
    assert sf.info(take.interlocutor.wav).frames == info.frames
