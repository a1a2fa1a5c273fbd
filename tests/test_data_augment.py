"""Mirroring augmentation (embody.data.augment) on the TWH-layout skeleton."""

from __future__ import annotations

import numpy as np
from genea_layout import sample_motion

from embody.data.augment import mirrored, mirrored_features, mirrored_name
from embody.motion import Motion, forward_kinematics
from embody.motion.features import FeatureSpec
from embody.motion.mirror import mirror_permutation


def _left_arm_only(n=60):
    from embody.data.synthetic_skeleton import skeleton

    sk = skeleton()  # symmetric by construction
    rot = np.zeros((n, sk.n_joints, 3))
    t = np.arange(n) / 30.0
    rot[:, sk.index("b_l_arm"), 2] = 0.5 * np.sin(2 * np.pi * t)
    rot[:, sk.index("b_l_forearm"), 1] = 0.3 * np.sin(3 * t)
    return Motion(sk, 30.0, np.zeros((n, 3)), rot)


def test_name():
    assert mirrored_name("trn_2023_v0_000") == "trn_2023_v0_000_mirrored"


def test_mirror_is_an_involution():
    m = sample_motion(0, 60)
    back = mirrored(mirrored(m))
    assert np.allclose(back.rotations, m.rotations) and np.allclose(back.root_translation, m.root_translation)


def test_mirrored_positions_are_the_reflection_with_sides_swapped():
    m = _left_arm_only()
    p, _ = forward_kinematics(m)
    q, _ = forward_kinematics(mirrored(m))
    perm = mirror_permutation(m.skeleton)
    expect = p[:, perm] * np.array([-1.0, 1.0, 1.0])
    # every joint but TWH's unpaired left deltoid helper (p_l_delt stays on the left side)
    keep = [j for j, n in enumerate(m.skeleton.names) if n != "p_l_delt"]
    assert np.allclose(q[:, keep], expect[:, keep], atol=1e-9)
    # the left wrist moved in the original; in the mirror it is the right wrist that moves
    names = m.skeleton.names
    assert np.ptp(q[:, names.index("b_r_wrist")], axis=0).max() > 0.05
    assert np.ptp(q[:, names.index("b_l_wrist")], axis=0).max() < 1e-9


def test_mirrored_features_move_the_other_arm():
    m = _left_arm_only()
    spec = FeatureSpec.twh_body()
    f = mirrored_features(m, spec)
    cols = spec.names()
    left = [i for i, c in enumerate(cols) if c.startswith("b_l_arm_")]
    right = [i for i, c in enumerate(cols) if c.startswith("b_r_arm_")]
    assert f.shape == (60, spec.dim)
    assert np.ptp(f[:, right], axis=0).max() > 0.4 and np.ptp(f[:, left], axis=0).max() < 1e-9
