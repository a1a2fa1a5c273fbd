"""The LDA feature vector and its inverse, and left/right mirroring."""

from __future__ import annotations

import numpy as np
import pytest
import test_motion_samples as S
from scipy.spatial.transform import Rotation

from embody.motion import (
    FeatureSpec,
    Motion,
    MotionFormatError,
    feature_origin,
    features_to_motion,
    forward_kinematics,
    mirror_motion,
    mirror_partner,
    motion_to_features,
    read_bvh,
)
from embody.motion.mirror import mirror_permutation


@pytest.fixture(scope="module")
def twh():
    from conftest import shared_path

    return read_bvh(shared_path("genea2023", "twh_sample2.bvh"))


def spinning_walk(n: int = 90) -> Motion:
    """Our own test motion: the root walks a curve while turning more than a full circle."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        m = read_bvh(S.write(Path(d) / "a.bvh", S.bvh_text(S.frames(n, seed=7))))
    t = np.arange(n) / 30.0
    yaw = 2.5 * np.pi * t / t[-1]
    tilt = Rotation.from_euler("ZX", np.stack([0.2 * np.sin(3 * t), 0.1 * np.cos(2 * t)], 1))
    m.rotations[:, 0] = (Rotation.from_rotvec(yaw[:, None] * [0, 1, 0]) * tilt).as_rotvec()
    m.root_translation[:] = np.stack([np.sin(t), 0.9 + 0.02 * np.sin(5 * t), 0.5 * t], 1)
    return Motion(m.skeleton, m.fps, m.root_translation, m.rotations)


def test_twh_features_round_trip_within_1e5_and_1mm(twh):
    spec = FeatureSpec.all_joints(twh.skeleton, ("b_root",))
    f = motion_to_features(twh, spec)
    assert f.shape == (941, spec.dim) and len(spec.names()) == spec.dim
    back = features_to_motion(f, spec, twh.skeleton, twh.fps, reference=twh, origin=feature_origin(twh))
    assert np.abs(motion_to_features(back, spec) - f).max() <= 1e-5
    p0, _ = forward_kinematics(twh)
    p1, _ = forward_kinematics(back)
    assert np.linalg.norm(p1 - p0, axis=-1).max() <= 1e-3


def test_twh_body_features_restore_unselected_joints_from_the_reference(twh):
    spec = FeatureSpec.twh_body()
    f = motion_to_features(twh, spec)
    assert f.shape == (941, 3 * 30 + 3 + 4)
    back = features_to_motion(
        f, spec, twh.skeleton, twh.fps, reference=twh, reference_frame=0, origin=feature_origin(twh)
    )
    assert np.abs(motion_to_features(back, spec) - f).max() <= 1e-5
    sk = twh.skeleton
    p0, _ = forward_kinematics(twh)
    p1, _ = forward_kinematics(back)
    body = [sk.index(n) for n in spec.joints]
    assert np.linalg.norm(p1[:, body] - p0[:, body], axis=-1).max() <= 1e-3
    # Fingers are frozen at the reference frame (LDA's JointSelector does the same).
    finger = sk.index("b_r_index2")
    np.testing.assert_allclose(back.rotations[:, finger], np.repeat(twh.rotations[:1, finger], 941, axis=0))
    # Without a reference, unselected joints sit at the rest pose.
    rest = features_to_motion(f, spec, sk, twh.fps)
    assert np.all(rest.rotations[:, finger] == 0.0)


def test_features_of_a_turning_root_are_heading_invariant_and_invert():
    m = spinning_walk()
    spec = FeatureSpec.all_joints(m.skeleton)
    f = motion_to_features(m, spec)
    dyaw = f[:, -1]
    fwd = Rotation.from_rotvec(m.rotations[:, 0]).apply([0.0, 0.0, 1.0])
    heading = np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))
    assert dyaw[0] == 0.0
    np.testing.assert_allclose(np.cumsum(dyaw), heading - heading[0], atol=1e-9)
    assert heading[-1] - heading[0] > 2 * np.pi  # more than a full turn, without wrap-around jumps
    back = features_to_motion(f, spec, m.skeleton, m.fps, origin=feature_origin(m))
    assert np.abs(motion_to_features(back, spec) - f).max() <= 1e-9
    np.testing.assert_allclose(forward_kinematics(back)[0], forward_kinematics(m)[0], atol=1e-9)
    # Turning and moving the whole clip leaves every feature unchanged.
    turn = Rotation.from_rotvec([0, 1.3, 0])
    rot = m.rotations.copy()
    rot[:, 0] = (turn * Rotation.from_rotvec(m.rotations[:, 0])).as_rotvec()
    moved = Motion(m.skeleton, m.fps, turn.apply(m.root_translation) + [4.0, 0.0, -2.0], rot)
    g = motion_to_features(moved, spec)
    np.testing.assert_allclose(g[:, 3:], f[:, 3:], atol=1e-9)
    rel = Rotation.from_rotvec(g[:, :3]).inv() * Rotation.from_rotvec(f[:, :3])
    assert rel.magnitude().max() < 1e-9
    # Default origin: integration starts at (0, 0) with identity heading.
    start = features_to_motion(f, spec, m.skeleton, m.fps)
    np.testing.assert_allclose(start.root_translation[0, [0, 2]], [0.0, 0.0], atol=1e-12)


def test_feature_inputs_are_checked(twh):
    spec = FeatureSpec.twh_body()
    f = motion_to_features(twh.slice(0, 5), spec)
    with pytest.raises(MotionFormatError, match=r"expected \(frames, 97\)"):
        features_to_motion(f[:, :-1], spec, twh.skeleton, 30)
    f[3, 7] = np.nan
    with pytest.raises(MotionFormatError, match="frame 3.*b_spine0_beta.*expected a finite"):
        features_to_motion(f, spec, twh.skeleton, 30)
    with pytest.raises(MotionFormatError, match="first joint must be the skeleton root"):
        motion_to_features(twh, FeatureSpec(("b_root",)))
    with pytest.raises(MotionFormatError, match="no joint 'nope'"):
        motion_to_features(twh, FeatureSpec(("body_world", "nope")))


def test_mirror_names():
    assert mirror_partner("b_l_wrist") == "b_r_wrist"
    assert mirror_partner("p_r_scap") == "p_l_scap"
    assert mirror_partner("LeftHandThumb1") == "RightHandThumb1"
    assert mirror_partner("b_spine0") is None


def test_mirror_twh_reflects_positions_and_is_an_involution(twh):
    m = twh.slice(0, 60)
    perm = mirror_permutation(m.skeleton)
    assert (perm != np.arange(m.n_joints)).sum() == 82 - 18  # 32 pairs; centre joints and p_l_delt stay
    mm = mirror_motion(m)
    p0, _ = forward_kinematics(m)
    p1, _ = forward_kinematics(mm)
    unpaired = m.skeleton.index("p_l_delt")
    check = [j for j in range(m.n_joints) if j != unpaired]
    flip = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(p1[:, check], (p0 * flip)[:, perm][:, check], atol=1e-9)
    again = mirror_motion(mm)
    np.testing.assert_allclose(again.rotations, m.rotations, atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(again)[0], p0, atol=1e-12)


def test_mirror_left_right_skeleton():
    from conftest import shared_path

    walk = read_bvh(shared_path("other-skeletons", "pymo_walk_120fps.bvh")).slice(0, 30)
    perm = mirror_permutation(walk.skeleton)
    names = walk.skeleton.names
    assert names[perm[names.index("LeftHand")]] == "RightHand"
    mm = mirror_motion(walk)
    p0, _ = forward_kinematics(walk)
    p1, _ = forward_kinematics(mm)
    # The walk's skeleton is symmetric up to its authoring precision, so joints mirror to ~1 cm.
    err = np.abs(p1 - (p0 * [-1.0, 1.0, 1.0])[:, perm]).max()
    asym = np.abs(walk.skeleton.offsets * [-1, 1, 1] - walk.skeleton.offsets[perm]).max()
    assert err <= 10 * asym + 1e-9
