"""The tie-to-speech measurement of docs/demo.md (``embody.demo.eval``): on freshly synthesised held-out
clips (a corpus seed training never used), beat consistency separates motion that follows its speech
(the corpus's own gestures) from the same motion scored against another clip's speech, and the bundled
demo model's motion follows its own speech more than mismatched speech (issue 9's "measurably tied").

Everything here is seeded (the corpus, espeak-ng's synthesis, the sampler), so the figures are fixed for
a given checkpoint; the margins below are about half the measured gaps (docs/demo.md), and a model whose
motion ignores the speech (the previous eps-prediction demo model: own 0.39 against 0.42 mismatched on
16 held-out clips, own higher in 9) fails them."""

from __future__ import annotations

import shutil

import pytest

pytestmark = [
    pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng synthesises the clips"),
    pytest.mark.slow,
]


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    from embody.demo.eval import held_out_clips

    return held_out_clips(tmp_path_factory.mktemp("held_out"), 8)  # as `python -m embody.demo.eval`


def test_metric_separates_own_from_mismatched_speech(clips):
    from embody.demo.eval import reference_tie

    tie = reference_tie(clips)
    assert tie["clips"] == 8
    assert tie["own"] > tie["mismatched"] + 0.1, tie
    assert tie["own_higher_in"] == tie["clips"], tie


def test_demo_model_motion_follows_its_own_speech(clips):
    import torch

    from embody.demo.assets import DEMO_CHECKPOINT
    from embody.demo.eval import tie_to_speech
    from embody.gesture.generate import GestureGenerator

    torch.set_num_threads(1)
    tie = tie_to_speech(GestureGenerator(DEMO_CHECKPOINT, "cpu"), clips)
    assert tie["clips"] == 8 and all(row["motion_beats"] > 0 for row in tie["per_clip"])  # it moves
    # measured with the bundled checkpoint: own 0.499, mismatched 0.445, own higher in 7 of 8
    assert tie["own"] > tie["mismatched"] + 0.025, tie
    assert tie["own_higher_in"] >= 6, tie
