"""The tie-to-speech measurement of docs/demo.md (``embody.demo.eval``): on freshly synthesised held-out
clips (a corpus seed training never used), beat consistency separates motion that follows its speech
(the corpus's own gestures) from the same motion scored against another clip's speech, and the bundled
demo model's motion follows its own speech more than mismatched speech (issue 9's "measurably tied").

Everything here is seeded (the corpus, espeak-ng's synthesis, the sampler), so the figures are fixed for
a given checkpoint. Four held-out clips (the first four of ``python -m embody.demo.eval``'s eight: half the
sampling time of eight), sampled with 8 DDIM steps instead of the checkpoint's 25 (a third of the
sampling time), keep the separation: the margin below is about half the measured gap, and a model whose
motion ignores the speech fails it (the previous eps-prediction demo model, git 064e991~1; on 16 clips
with 25 steps 0.39 against 0.42, own higher in 9, docs/demo.md). Measured on these four clips (own /
mismatched, own higher in):

    steps   bundled model          previous eps model
    25      0.483 / 0.436, 3 of 4  0.354 / 0.427, 2 of 4
    12      0.491 / 0.427, 3 of 4  0.361 / 0.425, 2 of 4
    8       0.521 / 0.419, 3 of 4  0.361 / 0.427, 2 of 4
"""

from __future__ import annotations

import shutil

import pytest

pytestmark = [
    pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng synthesises the clips"),
    pytest.mark.slow,
]
CLIPS = 4
STEPS = 8  # DDIM steps: the gap does not shrink with fewer (table above)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    from embody.demo.eval import held_out_clips

    return held_out_clips(tmp_path_factory.mktemp("held_out"), CLIPS)


def test_metric_separates_own_from_mismatched_speech(clips):
    from embody.demo.eval import reference_tie

    tie = reference_tie(clips)
    assert tie["clips"] == CLIPS
    assert tie["own"] > tie["mismatched"] + 0.1, tie
    assert tie["own_higher_in"] == tie["clips"], tie


def test_demo_model_motion_follows_its_own_speech(clips):
    import torch

    from embody.demo.assets import DEMO_CHECKPOINT
    from embody.demo.eval import tie_of
    from embody.gesture.generate import GestureGenerator

    torch.set_num_threads(1)
    gen = GestureGenerator(DEMO_CHECKPOINT, "cpu")
    motions = [gen.generate_motion(c.wav, c.tsv, c.interlocutor_wav, c.interlocutor_tsv, seed=0,
                                   sampler="ddim", steps=STEPS) for c in clips]  # tie_to_speech at STEPS
    tie = tie_of(motions, clips)
    assert tie["clips"] == CLIPS and all(row["motion_beats"] > 0 for row in tie["per_clip"])  # it moves
    # bundled checkpoint at 8 steps: own 0.521, mismatched 0.419 (gap 0.10), own higher in 3 of 4; the
    # previous eps model: 0.361, 0.427, 2 of 4, failing both asserts
    assert tie["own"] > tie["mismatched"] + 0.05, tie
    assert tie["own_higher_in"] >= 3, tie
