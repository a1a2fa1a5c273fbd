"""Motion, rotations, FK, resampling and the motion .npz: properties checked against scipy."""

from __future__ import annotations

import numpy as np
import pytest
import test_motion_samples as S
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from embody.motion import (
    Motion,
    MotionFormatError,
    Skeleton,
    forward_kinematics,
    load_motion,
    read_bvh,
    save_motion,
)
from embody.motion.bvh import motion_to_channels
from embody.motion.fk import fk_arrays, fk_reference
from embody.motion.rotations import unroll_rotvecs


def small_motion(tmp_path, n=6, seed=0) -> Motion:
    return read_bvh(S.write(tmp_path / f"s{seed}.bvh", S.bvh_text(S.frames(n, seed))))


angles = arrays(np.float64, (5, 5, 3), elements=st.floats(-400.0, 400.0, allow_nan=False))


@settings(max_examples=40, deadline=None)
@given(angles)
def test_euler_round_trip_reproduces_any_angles(a):
    sk = read_bvh_skeleton()
    # Skip gimbal lock, where Euler angles are not unique beyond their sum.
    assert_ok = np.abs(np.cos(np.deg2rad(a[..., 1]))) > 1e-3
    motion = Motion.from_euler(sk, 30.0, np.zeros((5, 3)), a)
    back = motion.euler()
    np.testing.assert_allclose(back[assert_ok], a[assert_ok], atol=1e-6)
    # Same rotations as scipy's own reading of those angles, whatever the representation.
    for j, order in enumerate(sk.rotation_orders):
        want = Rotation.from_euler(order, a[:, j], degrees=True)
        got = Rotation.from_rotvec(motion.rotations[:, j])
        assert np.all((want.inv() * got).magnitude() < 1e-9)


_SK: list[Skeleton] = []


def read_bvh_skeleton() -> Skeleton:
    if not _SK:
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory() as d:
            _SK.append(read_bvh(S.write(Path(d) / "a.bvh", S.bvh_text())).skeleton)
    return _SK[0]


def test_quaternion_matrix_euler_conversions_agree(tmp_path):
    m = small_motion(tmp_path)
    q = m.quaternions()
    mats = m.matrices()
    np.testing.assert_allclose(
        Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(mats.shape), mats, atol=1e-12
    )
    for other in (
        Motion.from_quaternions(m.skeleton, m.fps, m.root_translation, q, m.translations),
        Motion.from_matrices(m.skeleton, m.fps, m.root_translation, mats, m.translations),
        Motion.from_euler(m.skeleton, m.fps, m.root_translation, m.euler(), translations=m.translations),
    ):
        rel = Rotation.from_rotvec(other.rotations.reshape(-1, 3)).inv() * m.as_rotation()
        assert rel.magnitude().max() < 1e-9
        np.testing.assert_allclose(forward_kinematics(other)[0], forward_kinematics(m)[0], atol=1e-12)
    # A single order for all joints is also available.
    xyz = m.euler(order="XYZ", degrees=False)
    for j in range(m.n_joints):
        rel = Rotation.from_euler("XYZ", xyz[:, j]).inv() * Rotation.from_rotvec(m.rotations[:, j])
        assert rel.magnitude().max() < 1e-9


def test_unroll_removes_two_pi_jumps_from_a_spin():
    # A steady spin of 3 turns about a tilted axis: canonical rotvecs jump at every half turn.
    axis = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    theta = np.linspace(0.0, 6 * np.pi, 200)
    canon = Rotation.from_rotvec(theta[:, None] * axis).as_rotvec()
    assert np.linalg.norm(np.diff(canon, axis=0), axis=1).max() > np.pi  # the jump exists
    unrolled = unroll_rotvecs(canon)
    np.testing.assert_allclose(unrolled, theta[:, None] * axis, atol=1e-9)
    assert (Rotation.from_rotvec(unrolled).inv() * Rotation.from_rotvec(canon)).magnitude().max() < 1e-9


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, (30, 2, 3), elements=st.floats(-3.0, 3.0, allow_nan=False)))
def test_unroll_keeps_rotations_and_is_idempotent(rv):
    steps = np.cumsum(rv * 0.3, axis=0)
    canon = Rotation.from_rotvec(steps.reshape(-1, 3)).as_rotvec().reshape(steps.shape)
    u = unroll_rotvecs(canon)
    rel = Rotation.from_rotvec(u.reshape(-1, 3)).inv() * Rotation.from_rotvec(canon.reshape(-1, 3))
    assert rel.magnitude().max() < 1e-8
    np.testing.assert_allclose(unroll_rotvecs(u), u, atol=1e-12)


def test_vectorised_fk_matches_joint_by_joint_scipy(tmp_path):
    m = small_motion(tmp_path, n=8, seed=5)
    pos, rot = forward_kinematics(m)
    pos_ref, rot_ref = fk_reference(m)
    np.testing.assert_allclose(pos, pos_ref, atol=1e-12)
    np.testing.assert_allclose(rot, rot_ref, atol=1e-12)
    p2, r2 = fk_arrays(m.skeleton.parents, m.matrices(), m.local_translations())
    np.testing.assert_allclose(p2, pos, atol=1e-12)
    np.testing.assert_allclose(r2, rot, atol=1e-12)


def test_fk_of_twh_matches_reference(shared_file):
    m = read_bvh(shared_file("genea2023", "welcome.bvh")).slice(0, 20)
    pos, rot = forward_kinematics(m)
    pos_ref, rot_ref = fk_reference(m)
    np.testing.assert_allclose(pos, pos_ref, atol=1e-12)
    np.testing.assert_allclose(rot, rot_ref, atol=1e-12)


def test_resample_integer_ratio_keeps_frames_and_slerps_between(tmp_path):
    m = small_motion(tmp_path, n=9, seed=2)
    m.fps = 60.0
    half = m.resample(30.0)
    assert half.n_frames == 5 and half.fps == 30.0
    rel = Rotation.from_rotvec(half.rotations.reshape(-1, 3)).inv() * Rotation.from_rotvec(
        m.rotations[::2].reshape(-1, 3)
    )
    assert rel.magnitude().max() < 1e-9
    np.testing.assert_allclose(half.root_translation, m.root_translation[::2], atol=1e-12)
    double = m.resample(120.0)
    assert double.n_frames == 17
    # A midpoint is the slerp halfway: equal angle to both neighbours.
    r0 = Rotation.from_rotvec(m.rotations[3])
    r1 = Rotation.from_rotvec(m.rotations[4])
    mid = Rotation.from_rotvec(double.rotations[7])
    np.testing.assert_allclose((r0.inv() * mid).magnitude(), (mid.inv() * r1).magnitude(), atol=1e-9)
    np.testing.assert_allclose(
        double.root_translation[7], (m.root_translation[3] + m.root_translation[4]) / 2
    )


def test_resample_twh_60_to_30_matches_scipy_slerp(shared_file):
    from scipy.spatial.transform import Slerp

    m = read_bvh(shared_file("genea2023", "text2motion_waiter.bvh"))
    out = m.resample(25.0)
    assert out.n_frames == int((m.n_frames - 1) * 25 / 30) + 1
    t_new = np.arange(out.n_frames) / 25.0
    j = m.skeleton.index("b_r_forearm")
    want = Slerp(np.arange(m.n_frames) / 30.0, Rotation.from_rotvec(m.rotations[:, j]))(t_new)
    assert (want.inv() * Rotation.from_rotvec(out.rotations[:, j])).magnitude().max() < 1e-9
    assert np.linalg.norm(np.diff(out.rotations, axis=0), axis=-1).max() < np.pi


def test_resample_rejects_bad_fps(tmp_path):
    with pytest.raises(MotionFormatError, match="positive"):
        small_motion(tmp_path).resample(0)


def test_motion_rejects_inconsistent_arrays(tmp_path):
    m = small_motion(tmp_path)
    with pytest.raises(MotionFormatError, match=r"expected \(frames, 5, 3\)"):
        Motion(m.skeleton, 30, m.root_translation, m.rotations[:, :4])
    with pytest.raises(MotionFormatError, match=r"root_translation"):
        Motion(m.skeleton, 30, m.root_translation[:3], m.rotations)
    with pytest.raises(MotionFormatError, match="fps"):
        Motion(m.skeleton, -1, m.root_translation, m.rotations)
    with pytest.raises(MotionFormatError, match="parent"):
        Skeleton(["a", "b"], [-1, 5], np.zeros((2, 3)))


def test_motion_npz_round_trip_is_lossless(tmp_path, shared_file):
    for src in (shared_file("genea2023", "twh_sample1.bvh"), S.write(tmp_path / "a.bvh", S.bvh_text())):
        m = read_bvh(src)
        save_motion(m, tmp_path / "m.npz")
        back = load_motion(tmp_path / "m.npz")
        assert back.skeleton.names == m.skeleton.names and back.skeleton.channels == m.skeleton.channels
        assert back.fps == m.fps and back.skeleton.scale == m.skeleton.scale
        np.testing.assert_array_equal(back.rotations, m.rotations)
        np.testing.assert_array_equal(back.root_translation, m.root_translation)
        np.testing.assert_array_equal(motion_to_channels(back), motion_to_channels(m))
        save_motion(back, tmp_path / "m.bvh")
        np.testing.assert_allclose(
            motion_to_channels(read_bvh(tmp_path / "m.bvh")), motion_to_channels(m), atol=1e-6
        )


def test_programmatic_skeleton_defaults_and_write(tmp_path):
    sk = Skeleton(["root", "a", "b"], [-1, 0, 1], [[0, 1, 0], [0, 0.5, 0], [0.3, 0, 0]], scale=1.0)
    assert sk.channels[0][:3] == ("Xposition", "Yposition", "Zposition") and len(sk.channels[1]) == 3
    rv = np.zeros((3, 3, 3))
    rv[:, 1, 2] = np.linspace(0, 1, 3)
    m = Motion(sk, 30, np.tile([0.0, 1.0, 0.0], (3, 1)), rv)
    save_motion(m, tmp_path / "p.bvh")
    back = read_bvh(tmp_path / "p.bvh")
    assert back.skeleton.scale == 1.0  # a 1.5 m figure is read back as metres
    np.testing.assert_allclose(forward_kinematics(back)[0], forward_kinematics(m)[0], atol=1e-7)


def test_write_refuses_motion_the_channels_cannot_carry(tmp_path):
    sk = Skeleton(
        ["root", "a"],
        [-1, 0],
        [[0, 1, 0], [0, 0.5, 0]],
        channels=[("Zrotation", "Xrotation", "Yrotation"), ()],
    )
    rv = np.zeros((2, 2, 3))
    m = Motion(sk, 30, np.tile([0.0, 1.0, 0.0], (2, 1)), rv.copy())
    write_bvh_ok = tmp_path / "ok.bvh"
    save_motion(m, write_bvh_ok)  # nothing is lost: fine
    rv[1, 1, 0] = 0.2
    with pytest.raises(
        MotionFormatError, match=r"joint 'a' rotates in frame 1.*expected three rotation channels"
    ):
        save_motion(Motion(sk, 30, np.tile([0.0, 1.0, 0.0], (2, 1)), rv), tmp_path / "a.bvh")
    with pytest.raises(MotionFormatError, match=r"root 'root' moves in frame 0.*no position channels"):
        save_motion(Motion(sk, 30, np.zeros((2, 3)), np.zeros((2, 2, 3))), tmp_path / "b.bvh")


orders = st.lists(st.permutations("XYZ").map("".join), min_size=5, max_size=5)


@settings(max_examples=20, deadline=None)
@given(orders, arrays(np.float64, (3, 5, 3), elements=st.floats(-179.0, 179.0, allow_nan=False)))
def test_any_rotation_order_round_trips_through_bvh(tmp_path_factory, ords, a):
    text = S.HIERARCHY
    lines = text.splitlines()
    k = 0
    for i, ln in enumerate(lines):
        if "CHANNELS" in ln:
            head, _, _ = ln.partition("CHANNELS")
            pos = "Xposition Yposition Zposition " if k == 0 else ""
            n = 6 if k == 0 else 3
            lines[i] = f"{head}CHANNELS {n} {pos}" + " ".join(f"{c}rotation" for c in ords[k])
            k += 1
    hierarchy = "\n".join(lines) + "\n"
    a = np.round(a, 6)  # what the text holds
    data = np.concatenate([np.tile([0.0, 90.0, 0.0], (3, 1)), a.reshape(3, -1)], axis=1)
    d = tmp_path_factory.mktemp("o")
    m = read_bvh(S.write(d / "a.bvh", S.bvh_text(data, hierarchy=hierarchy)))
    assert m.skeleton.rotation_orders == list(ords)
    for j, o in enumerate(ords):
        want = Rotation.from_euler(o, a[:, j], degrees=True)
        assert ((want.inv() * Rotation.from_rotvec(m.rotations[:, j])).magnitude() < 1e-9).all()
    save_motion(m, d / "b.bvh")
    np.testing.assert_allclose(motion_to_channels(read_bvh(d / "b.bvh")), data, atol=1e-5)
