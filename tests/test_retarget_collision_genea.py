"""Retargeted GENEA clips pass `embody validate` on both robots: the retargeter keeps the MJCF's own
collision geoms apart (``retarget.collision``), so it prevents the self-contacts validation would catch
(Poppy's forearm into the chest/neck/head on twh_sample2, the OP3's clasped hands on twh_sample2), also on
the causal path (the per-frame IK's clearance penalty and the limiter's stopping-path check, no plan),
and Poppy's bust stays within its limits under gravity (twh_sample1). Third-party data; skipped when
absent. The clips are retargeted and validated once per session (``genea_clips``,
tests/_shared_artifacts.py), shared with test_retarget_genea and test_validate_servo."""

from __future__ import annotations

import numpy as np
import pytest
from _shared_artifacts import GENEA_WORKER

from retarget.pipeline import motion_targets, prepare, retarget_targets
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
    """twh_sample2 clasps the hands from frame ~380: the forearms' geom pair keeps its margin."""
    _, report = genea_clips.retargeted("op3", "twh_sample2")
    v = genea_clips.validated("op3", "twh_sample2")
    c = v.check("self_collision")
    assert c.passed and c.worst <= 1.0, format_table(v)
    assert v.passed, format_table(v)
    hand = [report["terms"][k]["after_limits"]["direction_error_deg"]["mean"] for k in ("l_hand", "r_hand")]
    assert sum(hand) / 2 <= 8.5  # measured 7.84 (the plan; 9.6 with the hand-placed keep-out and apart)


def _forearm_pair(coll) -> list[int]:
    return [k for k in range(coll.n_pairs) if set(coll.pair_bodies(k)) == {"l_el_link", "r_el_link"}]


def test_op3_ik_alone_keeps_the_forearms_clear_of_each_other_and_of_the_body(genea_clips):
    """The causal path (per-frame IK, then the limiter with its stopping-path check; what online
    retargeting without look-ahead and a ``planner: causal`` robot play) on twh_sample2's clasped hands
    and lap, by ``SelfCollision``'s own distances: the IK's soft penalty keeps every pair within a few
    millimetres of contact at worst (frame 898, where the clasped hands part in three frames) and the
    forearms apart; the limited path, which is what is played, touches nowhere."""
    op3 = genea_clips.robot("op3")
    motion = genea_clips.motion("twh_sample2")
    prep = prepare(op3, motion.skeleton)
    coll = prep.self_collision()
    ideal, final, _ = retarget_targets(prep, motion_targets(prep, motion), op3.rate_hz)
    forearms = _forearm_pair(coll)
    assert forearms
    for path, floor in ((ideal, -0.01), (final[:, prep.solved], 0.0)):  # measured -5.9 mm, +3.4 mm
        worst = np.full(coll.n_pairs, np.inf)
        for q in path:
            p = coll.near(q, 0.01, with_grad=False)
            np.minimum.at(worst, p.pair, p.distance)
        assert worst.min() > floor, coll.pair_bodies(int(np.argmin(worst)))
        assert worst[forearms].min() > 0.0  # the clasped forearms never touch
        assert (worst < coll.margin + 0.01).any()  # the clip does bring the arms near the body
