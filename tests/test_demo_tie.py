"""The tie-to-speech measurement of docs/demo.md (``embody.demo_eval``): on freshly synthesised held-out
clips, beat consistency separates motion that follows its speech (the corpus's own gestures) from the
same motion scored against another clip's speech. The demo model itself does NOT pass this yet (its
figures are at chance level, see docs/demo.md), so it is measured here but not asserted to be tied."""

from __future__ import annotations

import math
import shutil

import pytest

pytestmark = [
    pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng synthesises the clips"),
    pytest.mark.slow,
]


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    from embody.demo_eval import held_out_clips

    return held_out_clips(tmp_path_factory.mktemp("held_out"), 3)


def test_metric_separates_own_from_mismatched_speech(clips):
    from embody.demo_eval import reference_tie

    tie = reference_tie(clips)
    assert tie["clips"] >= 2
    assert tie["own"] > tie["mismatched"] + 0.1, tie
    assert tie["own_higher_in"] == tie["clips"], tie


def test_demo_model_is_measured_on_the_same_clips(clips):
    import torch

    from embody.demo_assets import DEMO_CHECKPOINT
    from embody.demo_eval import tie_to_speech
    from embody.gesture.generate import GestureGenerator

    torch.set_num_threads(1)
    tie = tie_to_speech(GestureGenerator(DEMO_CHECKPOINT, "cpu"), clips[:2])
    assert tie["clips"] == 2 and all(row["motion_beats"] > 0 for row in tie["per_clip"])  # it moves
    assert not math.isnan(tie["own"]) and not math.isnan(tie["mismatched"])
