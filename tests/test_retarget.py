"""Retargeting end to end: left is left, limits on random motions (both robots), online == offline,
resampling, and every bad-input path of ``embody retarget`` (message, exit code 2, no file written)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from retarget_helpers import arms_down, motion_from, random_motion, twh_like_skeleton

from embody.cli import main
from embody.motion import Motion, save_motion
from embody.robot import load_robot
from retarget import OnlineRetargeter, RetargetError, retarget_motion

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "configs" / "robots"


def _robot(name: str):
    # Both robots ship with a retarget section: a deleted one is a failure here, never a skip.
    spec = load_robot(ROBOTS_DIR / f"{name}.yaml")
    assert spec.retarget, f"{name}.yaml lost its retarget: section"
    return spec


@pytest.fixture(scope="module")
def op3():
    return _robot("op3")


def _within_limits(traj, spec):
    y = traj.positions
    assert (y >= spec.lower - 1e-12).all() and (y <= spec.upper + 1e-12).all()
    v = np.abs(np.diff(y, axis=0)) * traj.fps
    a = np.abs(np.diff(y, n=2, axis=0)) * traj.fps**2
    assert (v <= spec.max_velocity * (1 + 1e-9)).all()
    assert (a <= spec.max_acceleration * (1 + 1e-9) + 1e-9).all()


def test_left_is_left(op3):
    # Raise only the human's left arm (from hanging to 70 degrees above horizontal, sideways): only the
    # robot's left arm may move, carried by its shoulder joints; the right arm, the head and the legs
    # stay where they were (to the plan's QP tolerance: the interior-point solution moves joints whose
    # collision rows are active by up to ~5e-9 rad). (Above horizontal the left elbow bends a few
    # degrees: the OP3's shoulder keypoint sits 3.5 cm off the roll axis, so the hand direction needs that
    # small help.)
    T = 60
    rot = arms_down(T)
    sk = twh_like_skeleton()
    angle = np.radians(np.linspace(-80.0, 70.0, T))
    rot[:, sk.index("b_l_arm")] = np.stack([np.zeros(T), np.zeros(T), angle], axis=1)
    rot[:, sk.index("b_l_forearm")] = 0.0
    traj, _ = retarget_motion(motion_from(rot), op3)
    ptp = dict(zip(traj.names, np.ptp(traj.positions, axis=0), strict=True))
    moved = {n for n, d in ptp.items() if d > 1e-7}
    assert moved <= {"l_sho_pitch", "l_sho_roll", "l_el"}, f"unexpected joints moved: {sorted(moved)}"
    assert ptp["l_sho_roll"] > np.radians(100)
    assert ptp["l_el"] < np.radians(10)
    # From hanging to 20 degrees below horizontal the left shoulder joints alone do it.
    # (The plan starts the elbow's small bend early, by 0.09 deg here: it must be under way in time.)
    half = traj.positions[angle <= np.radians(-20.0)]
    moved_half = {n for n, d in zip(traj.names, np.ptp(half, axis=0), strict=True) if d > np.radians(0.5)}
    assert moved_half <= {"l_sho_pitch", "l_sho_roll"}, sorted(moved_half)
    # And the mirror image moves only the right arm.
    rot_r = arms_down(T)
    rot_r[:, sk.index("b_r_arm")] = np.stack([np.zeros(T), np.zeros(T), -angle], axis=1)
    rot_r[:, sk.index("b_r_forearm")] = 0.0
    traj_r, _ = retarget_motion(motion_from(rot_r), op3)
    moved_r = {n for n, d in zip(traj_r.names, np.ptp(traj_r.positions, axis=0), strict=True) if d > 1e-7}
    assert moved_r <= {"r_sho_pitch", "r_sho_roll", "r_el"} and "r_sho_roll" in moved_r, sorted(moved_r)


@pytest.mark.parametrize("robot", ["op3", "poppy_torso"])
# 12 examples per robot: a plan 5 % over the velocity limit fails on both (limiter_change_rad); the
# causal limiter itself is checked by test_retarget_limits.py and the causal-smoothing test below.
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), frames=st.integers(2, 40), amplitude=st.floats(0.0, 0.5),
       jumps=st.booleans(), smooth=st.sampled_from([None, 6.0]))
def test_random_motions_never_exceed_limits(robot, seed, frames, amplitude, jumps, smooth):
    spec = _robot(robot)
    traj, report = retarget_motion(random_motion(seed, frames, amplitude, jumps), spec, smoothing_hz=smooth)
    assert traj.names == tuple(spec.joint_names)
    _within_limits(traj, spec)
    assert report["limits"]["max_velocity_ratio"] <= 1 + 1e-9
    # the plan was feasible by construction: the causal limiter after it changed nothing
    assert report["optimisation"]["limiter_change_rad"] <= 1e-12


def test_online_equals_offline_without_smoothing(op3):
    # without look-ahead the online path is the causal limiter: the offline path's with optimise=False
    motion = random_motion(7, 50, 0.15, True)
    traj, _ = retarget_motion(motion, op3, optimise=False)
    online = OnlineRetargeter(op3, motion.skeleton)
    assert online.lag_frames == 0.0
    chunks, start = [], 0
    for size in (1, 7, 3, 20, 19):
        part = Motion(motion.skeleton, motion.fps, motion.root_translation[start:start + size],
                      motion.rotations[start:start + size])
        chunks.append(online.push(part))
        start += size
    assert np.array_equal(np.concatenate(chunks), traj.positions)


def test_online_causal_smoothing_states_its_lag_and_keeps_limits(op3):
    motion = random_motion(3, 40, 0.3, True)
    online = OnlineRetargeter(op3, motion.skeleton, smoothing_hz=8.0)
    assert 0.0 < online.lag_frames <= 1.0  # sqrt(2) / (2 pi 8 Hz) * 30 fps = 0.84 frames
    out = online.push(motion)
    traj, report = retarget_motion(motion, op3, smoothing_hz=8.0, online_smoothing=True)
    assert np.allclose(out, traj.positions)
    assert report["smoothing"]["lag_frames"] == pytest.approx(online.lag_frames)
    _within_limits(traj, op3)


def test_other_frame_rates_are_resampled_and_said(op3, tmp_path, capsys):
    motion = random_motion(1, 61, 0.05, False, fps=60.0)
    traj, report = retarget_motion(motion, op3)
    assert traj.fps == op3.rate_hz and traj.n_frames == 31
    assert report["resampled_from_fps"] == 60.0
    assert any("resampled from 60 fps" in n for n in report["notes"])
    src = tmp_path / "m60.npz"
    save_motion(motion, src)
    assert main(["retarget", str(src), "--robot", "op3", "-o", str(tmp_path / "t.npz")]) == 0
    assert "resampled from 60 fps to the robot's 30 Hz" in capsys.readouterr().err


def test_cli_writes_trajectory_and_report(op3, tmp_path, capsys):
    src = tmp_path / "m.npz"
    save_motion(random_motion(5, 30, 0.1, False), src)
    out, rep = tmp_path / "t.npz", tmp_path / "r.json"
    assert main(["retarget", str(src), "--robot", "op3", "-o", str(out), "--report", str(rep)]) == 0
    from embody.trajectory import load_trajectory

    traj = load_trajectory(out)
    assert traj.names == tuple(op3.joint_names) and traj.n_frames == 30
    report = json.loads(rep.read_text())
    for term in ("l_hand", "r_hand", "l_upper_arm", "r_upper_arm", "head"):
        t = report["terms"][term]
        assert set(t) >= {"before_limits", "after_limits", "weight"}
    assert {"frames_on_position_limit", "frames_limiter_active", "per_joint"} <= set(report["limits"])
    assert "hands_rms_arm_lengths_s3" in report["jerk"]
    assert "l_hand" in capsys.readouterr().out


# ---------------------------------------------------------------------------- bad input


def _run_bad(args, tmp_path, capsys) -> str:
    out = tmp_path / "never.npz"
    code = main([*args, "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()
    return err


def test_skeleton_missing_a_mapped_bone_is_named(op3, tmp_path, capsys):
    sk = twh_like_skeleton()
    keep = [i for i, n in enumerate(sk.names) if n not in ("b_r_wrist",)]
    from embody.motion import Skeleton

    small = Skeleton([sk.names[i] for i in keep], sk.parents[keep], sk.offsets[keep])
    src = tmp_path / "m.npz"
    save_motion(Motion(small, 30.0, np.zeros((5, 3)), np.zeros((5, len(keep), 3))), src)
    err = _run_bad(["retarget", str(src), "--robot", "op3"], tmp_path, capsys)
    assert "'b_r_wrist'" in err and "r_wrist" in err


def _robot_yaml_with(tmp_path, edit) -> Path:
    raw = yaml.safe_load((ROBOTS_DIR / "op3.yaml").read_text())
    raw["mjcf"] = str((ROBOTS_DIR / raw["mjcf"]).resolve())
    edit(raw["retarget"])
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_mapping_naming_an_unknown_robot_joint(op3, tmp_path, capsys):
    path = _robot_yaml_with(tmp_path, lambda r: r["joints"].append("l_wrist_yaw"))
    src = tmp_path / "m.npz"
    save_motion(random_motion(0, 5, 0.1, False), src)
    err = _run_bad(["retarget", str(src), "--robot", str(path)], tmp_path, capsys)
    assert "'l_wrist_yaw'" in err and "retarget.joints" in err


def test_mapping_naming_an_unknown_body(op3, tmp_path, capsys):
    def edit(r):
        r["points"]["l_wrist"] = {"body": "l_hand_link"}

    path = _robot_yaml_with(tmp_path, edit)
    src = tmp_path / "m.npz"
    save_motion(random_motion(0, 5, 0.1, False), src)
    err = _run_bad(["retarget", str(src), "--robot", str(path)], tmp_path, capsys)
    assert "'l_hand_link'" in err and "points.l_wrist" in err


def test_nan_frames_are_refused_naming_frame_and_joint(op3, tmp_path, capsys):
    motion = random_motion(0, 10, 0.1, False)
    motion.rotations[6, motion.skeleton.index("b_l_forearm"), 1] = np.nan
    with pytest.raises(RetargetError, match=r"frame 6: joint 'b_l_forearm'"):
        retarget_motion(motion, op3)
    bvh = tmp_path / "nan.bvh"
    from embody.motion import write_bvh

    write_bvh(random_motion(0, 4, 0.1, False), bvh)
    text = bvh.read_text().splitlines()
    fields = text[-2].split()
    fields[5] = "nan"
    text[-2] = " ".join(fields)
    bvh.write_text("\n".join(text) + "\n")
    err = _run_bad(["retarget", str(bvh), "--robot", "op3"], tmp_path, capsys)
    assert str(bvh) in err


def test_zero_length_motion(op3, tmp_path, capsys):
    sk = twh_like_skeleton()
    empty = Motion(sk, 30.0, np.zeros((0, 3)), np.zeros((0, sk.n_joints, 3)))
    with pytest.raises(RetargetError, match="zero frames"):
        retarget_motion(empty, op3)
    src = tmp_path / "empty.npz"
    save_motion(empty, src)
    err = _run_bad(["retarget", str(src), "--robot", "op3"], tmp_path, capsys)
    assert "zero frames" in err


def test_bad_smoothing_option(op3, tmp_path, capsys):
    src = tmp_path / "m.npz"
    save_motion(random_motion(0, 5, 0.1, False), src)
    err = _run_bad(["retarget", str(src), "--robot", "op3", "--smooth", "20"], tmp_path, capsys)
    assert "Nyquist" in err


def test_online_refuses_chunks_at_another_rate(op3):
    motion = random_motion(2, 10, 0.1, False, fps=60.0)
    online = OnlineRetargeter(op3, motion.skeleton)
    with pytest.raises(RetargetError, match="60 fps; online retargeting needs the robot's 30 Hz"):
        online.push(motion)


def test_head_turning_left_turns_the_robot_head_left(op3):
    # TWH faces +Z with left along +X: a turn about +Y by +30 degrees looks to the character's left.
    # The OP3's head_pan turns about +z (up), so looking left is positive pan; nothing else moves.
    T = 40
    rot = arms_down(T)
    sk = twh_like_skeleton()
    rot[:, sk.index("b_head")] = np.outer(np.radians(np.linspace(0.0, 30.0, T)), [0.0, 1.0, 0.0])
    traj, _ = retarget_motion(motion_from(rot), op3)
    pan = traj.column("head_pan")
    assert pan[-1] - pan[0] == pytest.approx(np.radians(30.0), abs=np.radians(2.0))
    moved = {n for n, d in zip(traj.names, np.ptp(traj.positions, axis=0), strict=True) if d > 1e-6}
    assert moved <= {"head_pan", "head_tilt"}, sorted(moved)


@pytest.mark.parametrize("where, key, hint", [
    ((), "posture_wieght", "posture_weight"),
    ((), "amplitud", "amplitude"),
    (("frame",), "forwrd", "forward"),
    (("terms", "l_hand"), "wieght", "weight"),
    (("points", "l_wrist"), "poss", "pos"),
    (("collision",), "wieght", "weight"),
    (("collision",), "margins", "margin"),
])
def test_a_typo_in_the_retarget_section_is_exit_2_naming_the_key(tmp_path, capsys, where, key, hint):
    from robot_yaml import op3_raw, write_robot

    raw = op3_raw()
    section = raw["retarget"]
    section.setdefault("collision", {"margin": 0.005})
    for part in where:
        section = section[part]
    section[key] = 1.0
    path = write_robot(tmp_path, raw)
    src = tmp_path / "m.npz"
    save_motion(random_motion(0, 3, 0.1, False), src)
    err = _run_bad(["retarget", str(src), "--robot", str(path)], tmp_path, capsys)
    dotted = ".".join(("retarget", *where, key))
    assert f"{dotted}: unknown key (did you mean '{hint}'?" in err


def test_a_typo_in_a_skeleton_file_is_refused_naming_the_key(tmp_path):
    from retarget.mapping import SKELETON_DIR, SkeletonMap

    raw = yaml.safe_load((SKELETON_DIR / "twh.yaml").read_text())
    raw["fram"] = "chest"
    path = tmp_path / "sk.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(RetargetError, match=r"sk.yaml: fram: unknown key \(did you mean 'frame'\?"):
        SkeletonMap.load(path)
