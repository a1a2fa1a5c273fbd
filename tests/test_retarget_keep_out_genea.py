"""Retargeted GENEA clips pass `embody validate` on both robots: the retargeter prevents the
self-contacts validation would catch (Poppy's forearm into the chest/neck/head on twh_sample2, the
OP3's clasped hands on twh_sample2) and Poppy's bust stays within its limits under gravity
(twh_sample1). Third-party data; skipped when absent. The clips are retargeted and validated once per
session (``genea_clips``, tests/_shared_artifacts.py), shared with test_retarget_genea and
test_validate_servo."""

from __future__ import annotations

import pytest
from _shared_artifacts import GENEA_WORKER

from sim.validate import format_table

pytestmark = GENEA_WORKER
CLIPS = ["twh_sample1", "twh_sample2", "text2motion_happy", "text2motion_waiter", "welcome"]


@pytest.mark.slow
@pytest.mark.parametrize("clip", CLIPS)
def test_poppy_genea_clip_passes_validation(genea_clips, clip):
    report = genea_clips.validated("poppy_torso", clip)
    assert report.passed, format_table(report)
    assert report.check("self_collision").worst <= 1.0
    assert report.check("limits_achieved").worst <= 1.0  # bust gravity sag kept inside by retarget.bounds


@pytest.mark.slow
def test_op3_clasped_hands_do_not_touch(genea_clips):
    """twh_sample2 clasps the hands from frame ~380: `apart` keeps the forearms off each other."""
    _, report = genea_clips.retargeted("op3", "twh_sample2")
    v = genea_clips.validated("op3", "twh_sample2")
    c = v.check("self_collision")
    assert c.passed and c.worst <= 1.0, format_table(v)
    assert v.passed, format_table(v)
    hand = [report["terms"][k]["after_limits"]["direction_error_deg"]["mean"] for k in ("l_hand", "r_hand")]
    assert sum(hand) / 2 <= 10.5  # measured 9.6 (8.9 without apart): the price stays small
