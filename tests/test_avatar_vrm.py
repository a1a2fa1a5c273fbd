"""VRM humanoid mapping and rest-pose alignment: bone directions, composed chains, handedness, bad files."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from embody.avatar.errors import AvatarError
from embody.avatar.handedness import MIRROR, to_unity_position, to_unity_quaternion
from embody.avatar.vrm import (
    VRM_BONES,
    VRM_REQUIRED,
    load_vrm_mapping,
    mapping_for_skeleton,
    retarget_vrm,
    rig_forward_kinematics,
)
from embody.motion import Motion, forward_kinematics, read_bvh


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0)))


@pytest.fixture(scope="module")
def twh() -> Motion:
    return read_bvh(shared_path("genea2023", "twh_sample1.bvh")).slice(0, 120)


@pytest.fixture(scope="module")
def zeggs() -> Motion:
    return read_bvh(shared_path("other-skeletons", "zeggs_pose_60fps.bvh"))


# (VRM bone, the VRM bone that starts where it ends, source joint at its start, source joint at its end)
TWH_SEGMENTS = [
    ("leftUpperArm", "leftLowerArm", "b_l_arm", "b_l_forearm"),
    ("leftLowerArm", "leftHand", "b_l_forearm", "b_l_wrist"),
    ("rightUpperArm", "rightLowerArm", "b_r_arm", "b_r_forearm"),
    ("rightLowerArm", "rightHand", "b_r_forearm", "b_r_wrist"),
    ("spine", "chest", "b_spine0", "b_spine2"),
    ("chest", "upperChest", "b_spine2", "b_spine3"),
    ("upperChest", "neck", "b_spine3", "b_neck0"),
    ("neck", "head", "b_neck0", "b_head"),
    ("leftShoulder", "leftUpperArm", "b_l_shoulder", "b_l_arm"),
    ("leftHand", "leftMiddleProximal", "b_l_wrist", "b_l_middle1"),
    ("leftIndexProximal", "leftIndexIntermediate", "b_l_index1", "b_l_index2"),
    ("leftUpperLeg", "leftLowerLeg", "b_l_upleg", "b_l_leg"),
    ("rightLowerLeg", "rightFoot", "b_r_leg", "b_r_foot_twist"),
]


def rig_directions(anim, motion, segments):
    """Max angle (deg) per segment between the VRM-like rig's bone and the human's, over all frames."""
    pos, _ = rig_forward_kinematics(anim.parents, anim.offsets, anim.local_quats, anim.hips_position)
    P, _ = forward_kinematics(motion)
    sk = motion.skeleton
    out = {}
    for bone, child, a, b in segments:
        rig = pos[:, anim.index(child)] - pos[:, anim.index(bone)]
        human = P[:, sk.index(b)] - P[:, sk.index(a)]
        out[bone] = float(_angle_deg(rig, human).max())
    return out


def test_shipped_mappings_cover_the_required_vrm_bones():
    for name in ("twh", "zeggs"):
        m = load_vrm_mapping(name)
        assert set(VRM_REQUIRED) <= set(m.bone_names)
        assert m.bone_names == [b for b in VRM_BONES if b in m.bone_names]  # hierarchy order
        optional = {"upperChest", "neck", "leftShoulder", "leftIndexProximal", "rightThumbDistal"}
        assert optional <= set(m.bone_names)


def test_mapping_is_picked_from_the_skeleton(twh, zeggs):
    assert mapping_for_skeleton(twh.skeleton).name == "twh"
    assert mapping_for_skeleton(zeggs.skeleton).name == "zeggs"
    walk = read_bvh(shared_path("other-skeletons", "pymo_walk_120fps.bvh"))
    with pytest.raises(AvatarError, match="no VRM mapping .* fits this skeleton.*--skeleton"):
        mapping_for_skeleton(walk.skeleton)


def test_twh_bone_directions_reproduced_by_a_vrm_t_pose_rig(twh):
    anim = retarget_vrm(twh)
    worst = rig_directions(anim, twh, TWH_SEGMENTS)
    assert max(worst.values()) < 2.0, worst
    # The head has no VRM child: its orientation carries the human head (top-of-head direction).
    P, _ = forward_kinematics(twh)
    sk = twh.skeleton
    h = anim.index("head")
    rig = np.einsum("tij,j->ti", anim.world_rotations[:, h], anim.tpose_directions[h])
    human = P[:, sk.index("b_head_null")] - P[:, sk.index("b_head")]
    assert _angle_deg(rig, human).max() < 2.0


def test_zeggs_bone_directions_reproduced(zeggs):
    anim = retarget_vrm(zeggs)
    segments = [
        ("leftUpperArm", "leftLowerArm", "LeftArm", "LeftForeArm"),
        ("rightLowerArm", "rightHand", "RightForeArm", "RightHand"),
        ("chest", "upperChest", "Spine1", "Spine3"),
        ("neck", "head", "Neck", "Head"),
        ("leftUpperLeg", "leftLowerLeg", "LeftUpLeg", "LeftLeg"),
    ]
    worst = rig_directions(anim, zeggs, segments)
    assert max(worst.values()) < 2.0, worst


def _one_frame(motion: Motion, **rotvecs: np.ndarray) -> Motion:
    rot = np.zeros((1, motion.n_joints, 3))
    for joint, rv in rotvecs.items():
        rot[0, motion.skeleton.index(joint)] = rv
    return Motion(motion.skeleton, motion.fps, motion.skeleton.offsets[:1].copy(), rot)


def test_source_t_pose_is_near_the_vrm_t_pose(twh, zeggs):
    """A talker in the T-pose leaves the avatar in (almost) its T-pose: only the few-degree turns that
    point the limbs exactly along the human's remain (TWH's shins lean 4.6 degrees)."""
    zeggs_t = _one_frame(zeggs, LeftShoulder=[0, 0, -np.pi / 2], RightShoulder=[0, 0, np.pi / 2])
    for motion in (_one_frame(twh), zeggs_t):
        anim = retarget_vrm(motion)
        angles = np.degrees(Rotation.from_quat(anim.local_quats[0]).magnitude())
        worst = dict(zip(anim.bones, angles.round(2), strict=True))
        assert angles.max() < 6.0, worst
        torso = [anim.index(b) for b in ("hips", "spine", "chest", "upperChest", "neck", "head")]
        assert angles[torso].max() < 1e-6, worst


def test_twist_joint_composes_into_the_upper_arm(twh):
    """Rolling TWH's b_l_arm_twist or b_l_arm by the same rotation gives the same VRM upper arm: the
    twist joint is collapsed into the VRM bone, and the forearm does not inherit a spurious turn."""
    roll = np.array([np.radians(50.0), 0.0, 0.0])  # about the arm's own axis (+X in the T-pose)
    swing = Rotation.from_euler("z", 35, degrees=True)
    both = (swing * Rotation.from_rotvec(roll)).as_rotvec()
    a = retarget_vrm(_one_frame(twh, b_l_arm=both))
    b = retarget_vrm(_one_frame(twh, b_l_arm=swing.as_rotvec(), b_l_arm_twist=roll))
    ua, la = a.index("leftUpperArm"), a.index("leftLowerArm")
    ra, rb = Rotation.from_quat(a.local_quats[0, ua]), Rotation.from_quat(b.local_quats[0, ua])
    assert np.degrees((ra.inv() * rb).magnitude()) < 1e-6
    assert np.degrees((ra.inv() * Rotation.from_quat(a.local_quats[0, ua])).magnitude()) < 1e-6
    # The roll is really there (about the bone axis) and the forearm's local rotation is unchanged.
    base = retarget_vrm(_one_frame(twh, b_l_arm=swing.as_rotvec()))
    extra = Rotation.from_quat(base.local_quats[0, ua]).inv() * ra
    assert abs(np.degrees(extra.magnitude()) - 50.0) < 3.0
    fore_base, fore = Rotation.from_quat(base.local_quats[0, la]), Rotation.from_quat(a.local_quats[0, la])
    assert np.degrees((fore_base.inv() * fore).magnitude()) < 1e-6


def test_scapula_joint_is_composed_into_the_shoulder(twh):
    """Turning TWH's p_l_scap (between the clavicle joint and the arm) moves the VRM shoulder so the
    shoulder bone points at the arm joint, and the upper arm still points where the human's does."""
    motion = _one_frame(twh, p_l_scap=[np.radians(70.0), 0, 0], b_l_shoulder=[0, np.radians(-10.0), 0])
    anim = retarget_vrm(motion)
    P, _ = forward_kinematics(motion)
    sk = motion.skeleton
    s = anim.index("leftShoulder")
    rig = anim.world_rotations[0, s] @ anim.tpose_directions[s]
    human = P[0, sk.index("b_l_arm")] - P[0, sk.index("b_l_shoulder")]
    assert _angle_deg(rig, human) < 1e-4
    # Taking the clavicle joint's rotation alone would miss the scapula's turn of the arm joint.
    naive = Rotation.from_rotvec([0, np.radians(-10.0), 0]).apply(anim.tpose_directions[s])
    assert _angle_deg(naive, human) > 4.0
    worst = rig_directions(anim, motion, TWH_SEGMENTS[:2])
    assert max(worst.values()) < 1e-3


# ------------------------------------------------------------------------------------ handedness
quats = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


@settings(max_examples=50, deadline=None)
@given(q=quats, p=st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=3))
def test_unity_conversion_is_the_mirror_of_the_same_rotation(q, p):
    q = np.asarray(q) / np.linalg.norm(q)
    S = np.diag(MIRROR)
    R = Rotation.from_quat(q).as_matrix()
    Ru = Rotation.from_quat(to_unity_quaternion(q)).as_matrix()
    np.testing.assert_allclose(Ru, S @ R @ S, atol=1e-9)
    # Rotating then mirroring == mirroring then rotating in Unity.
    np.testing.assert_allclose(to_unity_position(R @ np.asarray(p)), Ru @ to_unity_position(p), atol=1e-9)


def test_left_stays_left_in_unity(twh):
    """The human's left arm (+X in BVH) drives the avatar's LeftUpperArm, which in Unity (the avatar
    facing +Z) lies on the avatar's left, -X; raising the human's left arm raises the avatar's left."""
    raise_left = Rotation.from_euler("z", 80, degrees=True).as_rotvec()  # +X arm turned up towards +Y
    anim = retarget_vrm(_one_frame(twh, b_l_arm=raise_left))
    offs = to_unity_position(anim.offsets)
    q = to_unity_quaternion(anim.local_quats)
    pos, _ = rig_forward_kinematics(anim.parents, offs, q, to_unity_position(anim.hips_position))
    hips = pos[0, anim.index("hips")]
    lh, rh = pos[0, anim.index("leftHand")] - hips, pos[0, anim.index("rightHand")] - hips
    assert lh[0] < -0.1 and rh[0] > 0.5  # left hand on the avatar's left (-X), right arm out to +X
    assert lh[1] > 0.5  # the raised arm is the left one


# ------------------------------------------------------------------------------------ bad files
def _write(tmp_path, text: str):
    path = tmp_path / "vrm_bad.yaml"
    path.write_text(text)
    return path


BASE = (
    "bones:\n  hips: {joints: [b_root]}\n  spine: {joints: [b_spine0], end: b_spine1}\n"
    "  head: {joints: [b_head]}\n"
    + "".join(
        f"  {s}UpperArm: {{joints: [b_{c}_arm], end: b_{c}_forearm}}\n"
        f"  {s}LowerArm: {{joints: [b_{c}_forearm], end: b_{c}_wrist}}\n"
        f"  {s}Hand: {{joints: [b_{c}_wrist]}}\n"
        f"  {s}UpperLeg: {{joints: [b_{c}_upleg], end: b_{c}_leg}}\n"
        f"  {s}LowerLeg: {{joints: [b_{c}_leg], end: b_{c}_foot_twist}}\n"
        f"  {s}Foot: {{joints: [b_{c}_foot]}}\n"
        for s, c in (("left", "l"), ("right", "r"))
    )
)


def test_minimal_mapping_works_without_optional_bones(tmp_path, twh):
    anim = retarget_vrm(twh.slice(0, 5), _write(tmp_path, BASE))
    assert "chest" not in anim.bones and anim.parents[anim.index("head")] == anim.index("spine")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t + "  tail: {joints: [b_root]}\n", r"\['tail'\] are not VRM humanoid bones"),
        (lambda t: t.replace("  head: {joints: [b_head]}\n", ""), r"required VRM bones \['head'\]"),
        (lambda t: t.replace("{joints: [b_head]}", "{joints: [b_head], roll: 3}"),
         r"bones.head.roll: unknown key \(expected one of: align, direction, end, joints\)"),
        (lambda t: t.replace("{joints: [b_head]}", "{joints: []}"), "bones.head.joints: 'joints' must be"),
        (lambda t: t.replace("{joints: [b_head]}", "{joints: [b_head], align: twist}"), "align 'twist'"),
        (lambda t: t.replace("{joints: [b_head]}", "{joints: [b_head], align: direction}"), "needs an 'end'"),
        (lambda t: t.replace("[b_head]", "[b_skull]"), "bones.head: joint 'b_skull' is not in the skeleton"),
        (lambda t: t.replace("[b_spine0]", "[b_spine1, b_spine0]"), "'b_spine0' is not below 'b_spine1'"),
        (lambda t: t.replace("end: b_spine1", "end: b_root"), "end 'b_root' is not below 'b_spine0'"),
        (lambda t: t.replace("[b_head]}", "[b_head], end: end_site}"), "'b_head' has no End Site"),
        (lambda t: t.replace("{joints: [b_l_wrist]}", "{joints: [b_l_foot]}"), "not below its VRM parent"),
        (lambda t: t + "tpose: {b_nothing: [0, 0, 90]}\n", "tpose.b_nothing: joint 'b_nothing' is not in"),
        (lambda t: t + "tpose: {b_root: [0, 90]}\n", r"tpose.b_root: expected 3 values, got 2"),
        (lambda t: t + "extra: 1\n", r"extra: unknown key \(expected one of: bones, description, name, "
                                      r"tpose\)"),
        (lambda t: "bones: [hips]\n", "'bones:' must map VRM bone names"),
        (lambda t: "bones: {hips: [\n", "not valid YAML"),
    ],
)
def test_bad_mapping_files_are_one_line_errors(tmp_path, twh, edit, message):
    path = _write(tmp_path, edit(BASE))
    with pytest.raises(AvatarError, match=message) as info:
        retarget_vrm(twh.slice(0, 2), path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert info.value.exit_code == 2


def test_unknown_mapping_name_lists_the_known_ones():
    with pytest.raises(AvatarError, match=r"no VRM mapping named 'robot'.*\['twh', 'zeggs'\]"):
        load_vrm_mapping("robot")


# ------------------------------------------- properties on the project's own TWH-layout skeleton
# (no third-party data: these run on a fresh machine too)
def _synthetic():
    from embody.data.synthetic_skeleton import skeleton

    return skeleton()


SYNTH = _synthetic()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.05, 3.0))
def test_any_pose_of_the_twh_layout_is_reproduced(seed, scale):
    """Random rotations on every joint (T = 4 frames): every VRM bone points where its source chain
    points (direction-aligned bones in the ideal rig, rest-aligned ones from the source's T-pose)."""
    rot = np.random.default_rng(seed).normal(0.0, scale, (4, SYNTH.n_joints, 3))
    root = np.tile(SYNTH.offsets[0], (4, 1))
    motion = Motion(SYNTH, 30.0, root, rot)
    anim = retarget_vrm(motion)
    P, _ = forward_kinematics(motion)
    for b, bm in enumerate(anim.mapping.bones):
        if bm.end is None or bm.end == "end_site":
            continue
        rig = np.einsum("tij,j->ti", anim.world_rotations[:, b], anim.tpose_directions[b])
        human = P[:, SYNTH.index(bm.end)] - P[:, SYNTH.index(bm.joints[0])]
        assert _angle_deg(rig, human).max() < 1e-3, bm.vrm
    # Local rotations compose back to the world rotations, and quaternions are unit.
    np.testing.assert_allclose(np.linalg.norm(anim.local_quats, axis=-1), 1.0, atol=1e-9)
    _, W = rig_forward_kinematics(anim.parents, anim.offsets, anim.local_quats, anim.hips_position)
    np.testing.assert_allclose(W, anim.world_rotations, atol=1e-9)


def test_synthetic_t_pose_is_the_vrm_t_pose():
    motion = Motion(SYNTH, 30.0, SYNTH.offsets[:1].copy(), np.zeros((1, SYNTH.n_joints, 3)))
    anim = retarget_vrm(motion)
    angles = np.degrees(Rotation.from_quat(anim.local_quats[0]).magnitude())
    assert angles.max() < 6.0
    # The rig's T-pose arms lie along +-X, legs down: a VRM T-pose.
    i = anim.index
    np.testing.assert_allclose(anim.tpose_directions[i("leftUpperArm")], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(anim.tpose_directions[i("rightLowerArm")], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(anim.tpose_directions[i("leftUpperLeg")], [0, -1, 0], atol=1e-12)


def test_omitted_bones_fold_into_their_parents(twh):
    """An avatar without upperChest or shoulders: the chest then spans to the neck, the arms hang from
    it, and every remaining bone still points where the human's does."""
    full = load_vrm_mapping("twh")
    lean = full.without(["UpperChest", "leftShoulder", "rightShoulder", "leftLittleDistal"])
    assert not {"upperChest", "leftShoulder", "leftLittleDistal"} & set(lean.bone_names)
    chest = lean.bones[lean.bone_names.index("chest")]
    assert chest.joints == ("b_spine2", "b_spine3") and chest.end == "b_neck0"
    anim = retarget_vrm(twh, lean)
    assert anim.parents[anim.index("leftUpperArm")] == anim.index("chest")
    segments = [s for s in TWH_SEGMENTS if s[0] not in ("chest", "upperChest", "leftShoulder")]
    segments.append(("chest", "neck", "b_spine2", "b_neck0"))
    worst = rig_directions(anim, twh, segments)
    assert max(worst.values()) < 2.0, worst
    with pytest.raises(AvatarError, match="cannot omit 'head': every VRM avatar has it"):
        full.without(["head"])
    with pytest.raises(AvatarError, match="cannot omit 'tail'"):
        full.without(["tail"])


def test_quaternions_stay_on_one_hemisphere_over_time():
    """A bone turning steadily through 360 degrees: consecutive quaternions never jump sign."""
    T = 90
    rot = np.zeros((T, SYNTH.n_joints, 3))
    rot[:, SYNTH.index("b_l_forearm"), 1] = np.linspace(0, 2 * np.pi, T)
    anim = retarget_vrm(Motion(SYNTH, 30.0, np.tile(SYNTH.offsets[0], (T, 1)), rot))
    q = anim.local_quats
    assert (np.einsum("tbi,tbi->tb", q[1:], q[:-1]) > 0).all()
