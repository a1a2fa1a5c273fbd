"""Quality on the real GENEA 2023 samples (third-party data in ../shared/data; skipped when absent).

OP3: the trajectory (with the real joint, velocity and acceleration limits) is replayed on an
independent model, ``op3_body25_keypoints.xml`` (Menagerie's OP3 with BODY_25 keypoint sites), and
compared with the human in the same body frame. Poppy Torso: the quality report's own figures.
"""

from __future__ import annotations

import numpy as np
import pytest
from _shared_artifacts import GENEA_WORKER
from conftest import shared_path

from retarget.pipeline import prepare
from retarget.report import keypoint_figures

pytestmark = GENEA_WORKER
CLIPS = ["twh_sample1", "twh_sample2", "text2motion_happy", "text2motion_waiter", "welcome"]
SITES = {f"{s}_{p}": f"BODY_25:{S}{P}" for s, S in (("l", "L"), ("r", "R"))
         for p, P in (("shoulder", "Shoulder"), ("elbow", "Elbow"), ("wrist", "Wrist"))}
CHAINS = {s: (f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist") for s in "lr"}


def _pooled(per_clip: dict, key: str) -> float:
    """Frame-weighted mean over every clip and both arms."""
    total = sum(c["frames"] * (c["l"][key]["mean"] + c["r"][key]["mean"]) / 2 for c in per_clip.values())
    return total / sum(c["frames"] for c in per_clip.values())


@pytest.fixture(scope="module")
def op3_figures(genea_clips):
    keypoints = shared_path("robots", "robotis_op3", "op3_body25_keypoints.xml")
    spec = genea_clips.robot("op3")
    out = {}
    for clip in CLIPS:
        motion = genea_clips.motion(clip)
        traj, report = genea_clips.retargeted("op3", clip)
        assert report["limits"]["max_velocity_ratio"] <= 1 + 1e-9
        assert report["limits"]["max_acceleration_ratio"] <= 1 + 1e-9
        prep = prepare(spec, motion.skeleton)
        figs = keypoint_figures(prep, motion, traj.positions, keypoints, "body_link", SITES, CHAINS)
        out[clip] = {"frames": traj.n_frames, **figs}
    return out


def _clip_mean(per_clip: dict, key: str) -> float:
    """Mean over clips of each clip's mean (both arms): every clip counts once, whatever its length."""
    return float(np.mean([(c["l"][key]["mean"] + c["r"][key]["mean"]) / 2 for c in per_clip.values()]))


@pytest.mark.slow
def test_op3_on_genea_samples_measured_with_body25_keypoints(op3_figures):
    # The figures, averaged over the five GENEA samples (each clip once).
    hand = _clip_mean(op3_figures, "hand_direction_error_deg")
    reach = _clip_mean(op3_figures, "reach_error")
    upper = _clip_mean(op3_figures, "upper_arm_direction_error_deg")
    print(f"OP3 over {len(op3_figures)} clips: hand {hand:.2f} deg, reach {reach:.3f}, "
          f"upper arm {upper:.1f} deg")
    assert hand <= 5.0
    assert reach <= 0.08
    assert upper <= 45.0
    # Pooled over all frames the two long TWH clips weigh more: twh_sample1 is faster than the OP3's
    # 206 deg/s servos (hand ~4 deg with the plan, ~10 with the causal limiter) and twh_sample2 keeps the
    # hands at the chest and lap, where a 3-DOF arm must swing its elbow out (upper arm ~75 deg) and the
    # collision geoms stop the forearms short of the body (hand ~8 deg). Measured with the plan: hand
    # 4.54, upper arm 53.1 (7.1 / 53.4 with the causal limiter and the keep-out boxes of before).
    hand_f = _pooled(op3_figures, "hand_direction_error_deg")
    upper_f = _pooled(op3_figures, "upper_arm_direction_error_deg")
    print(f"OP3 pooled over frames: hand {hand_f:.2f} deg, upper arm {upper_f:.1f} deg")
    assert hand_f <= 7.5
    assert upper_f <= 55.0


@pytest.mark.slow
def test_op3_slow_clips_track_closely(op3_figures):
    # Clips whose hands move within the servos' speed (generated gestures, the welcome clip) are followed
    # within a few degrees; the fast TWH clips are bounded by the 206 deg/s velocity limit instead.
    for clip in ("text2motion_happy", "text2motion_waiter", "welcome"):
        c = op3_figures[clip]
        assert np.mean([c[s]["hand_direction_error_deg"]["mean"] for s in "lr"]) <= 5.0, clip


@pytest.mark.slow
def test_poppy_torso_matches_hand_and_elbow_together(genea_clips):
    spec = genea_clips.robot("poppy_torso")
    assert spec.retarget, "poppy_torso.yaml has no retarget: section"  # a failure, not a skip
    hands, uppers, frames = [], [], []
    for clip in CLIPS:
        traj, report = genea_clips.retargeted("poppy_torso", clip)
        t = report["terms"]
        after = {name: term["after_limits"]["direction_error_deg"]["mean"] for name, term in t.items()
                 if "direction_error_deg" in term["after_limits"]}
        hands.append((after["l_hand"] + after["r_hand"]) / 2)
        uppers.append((after["l_upper_arm"] + after["r_upper_arm"]) / 2)
        frames.append(traj.n_frames)
    hand = np.average(hands, weights=frames)
    upper = np.average(uppers, weights=frames)
    print(f"Poppy Torso pooled: hand {hand:.2f} deg, upper arm {upper:.1f} deg")
    assert hand <= 8.0
    assert upper <= 10.0  # the upper-arm twist joint lets the elbow follow too (OP3: ~40 deg)


def test_zeggs_skeleton_is_picked_and_resampled(tmp_path, capsys):
    from embody.cli import main

    src = shared_path("other-skeletons", "zeggs_pose_60fps.bvh")
    out = tmp_path / "z.npz"
    assert main(["retarget", str(src), "--robot", "op3", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "using skeleton mapping zeggs.yaml" in err and "resampled from 60 fps" in err
    assert out.exists()
