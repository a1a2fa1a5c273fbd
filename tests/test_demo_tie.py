"""The tie-to-speech measurement of docs/demo.md (``embody.demo.eval``): on freshly synthesised held-out
clips (a corpus seed training never used), beat consistency separates motion that follows its speech
(the corpus's own gestures) from the same motion scored against another clip's speech, and the bundled
demo model's motion follows its own speech more than mismatched speech (issue 9's "measurably tied").

Everything here is seeded (the corpus, espeak-ng's synthesis, the sampler), so the figures are fixed for
a given checkpoint. Four held-out clips (the first four of ``python -m embody.demo.eval``'s eight: half the
sampling time of eight) keep the separation: the margins below are about half the measured gaps, and a
model whose motion ignores the speech fails them (the previous eps-prediction demo model, git 064e991~1:
own 0.357 against 0.428 mismatched on these four clips, own higher in 2 of 4; on 16 clips 0.39 against
0.42, own higher in 9, docs/demo.md)."""

from __future__ import annotations

import shutil

import pytest

pytestmark = [
    pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng synthesises the clips"),
    pytest.mark.slow,
]
CLIPS = 4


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
    from embody.demo.eval import tie_to_speech
    from embody.gesture.generate import GestureGenerator

    torch.set_num_threads(1)
    tie = tie_to_speech(GestureGenerator(DEMO_CHECKPOINT, "cpu"), clips)
    assert tie["clips"] == CLIPS and all(row["motion_beats"] > 0 for row in tie["per_clip"])  # it moves
    # measured with the bundled checkpoint: own 0.494, mismatched 0.442, own higher in 3 of 4 (on eight
    # clips: 0.499, 0.445, 7 of 8); the previous eps model: 0.357, 0.428, 2 of 4, failing both asserts
    assert tie["own"] > tie["mismatched"] + 0.025, tie
    assert tie["own_higher_in"] >= 3, tie
