"""BVH reading and writing: the shared third-party files and small hand-written ones."""

from __future__ import annotations

import numpy as np
import pytest
import test_motion_samples as S
from conftest import shared_path

from embody.motion import Motion, forward_kinematics, read_bvh, write_bvh
from embody.motion.bvh import motion_to_channels
from embody.motion.skeleton import detect_units

SHARED_BVH = [
    ("genea2023", "twh_sample1.bvh", 759, 30.0, 83),
    ("genea2023", "twh_sample2.bvh", 941, 30.0, 83),
    ("genea2023", "text2motion_waiter.bvh", 125, 30.0, 83),
    ("genea2023", "text2motion_happy.bvh", 326, 30.0, 83),
    ("genea2023", "welcome.bvh", 216, 30.0, 83),
    ("other-skeletons", "zeggs_pose_60fps.bvh", 5, 60.0, 75),
    ("other-skeletons", "pymo_walk_120fps.bvh", 1064, 120.0, 23),
]
TWH = ["twh_sample1.bvh", "twh_sample2.bvh"]


def raw_channels(path) -> np.ndarray:
    """The file's frame numbers, parsed independently of the reader (plain str.split)."""
    lines = path.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    return np.array([[float(v) for v in ln.split()] for ln in lines[start:] if ln.strip()])


def assert_channels_close(a: np.ndarray, b: np.ndarray, motion: Motion) -> None:
    """Angles within 1e-4 degrees and positions within 1e-6 m (file units * scale)."""
    is_pos = np.array([c.endswith("position") for ch in motion.skeleton.channels for c in ch])
    ang_err = np.abs(a[:, ~is_pos] - b[:, ~is_pos]).max(initial=0.0)
    pos_err = np.abs(a[:, is_pos] - b[:, is_pos]).max(initial=0.0) * motion.skeleton.scale
    assert ang_err <= 1e-4, ang_err
    assert pos_err <= 1e-6, pos_err


@pytest.mark.parametrize("folder,name,frames,fps,joints", SHARED_BVH)
def test_shared_bvh_reads_and_round_trips(tmp_path, folder, name, frames, fps, joints):
    path = shared_path(folder, name)
    motion = read_bvh(path)
    assert (motion.n_frames, motion.fps, motion.n_joints) == (frames, fps, joints)
    # The Motion reproduces the file's own numbers ...
    assert_channels_close(motion_to_channels(motion), raw_channels(path), motion)
    # ... and so does read -> write -> read.
    out = tmp_path / "out.bvh"
    write_bvh(motion, out)
    again = read_bvh(out)
    assert again.skeleton.names == motion.skeleton.names
    np.testing.assert_array_equal(again.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_allclose(again.skeleton.offsets, motion.skeleton.offsets, atol=1e-8)
    assert len(again.skeleton.end_sites) == len(motion.skeleton.end_sites)
    assert again.skeleton.channels == motion.skeleton.channels
    assert again.fps == motion.fps
    assert_channels_close(motion_to_channels(again), raw_channels(path), motion)
    # Exp-maps are continuous: no 2*pi jump between consecutive frames.
    if motion.n_frames > 1:
        assert np.linalg.norm(np.diff(motion.rotations, axis=0), axis=-1).max() < np.pi


@pytest.mark.parametrize("name", TWH)
def test_twh_position_channels_replace_offsets_head_at_human_height(name):
    motion = read_bvh(shared_path("genea2023", name))
    sk = motion.skeleton
    assert sk.scale == 0.01  # centimetres detected
    assert sk.has_position.all()
    pos, rot = forward_kinematics(motion)
    floor = min(pos[0, sk.index("b_l_foot"), 1], pos[0, sk.index("b_r_foot"), 1]) - 0.1
    head = pos[0, sk.index("b_head"), 1]
    assert 1.4 <= head - floor <= 1.9 and 1.4 <= head <= 1.9
    for side in "lr":
        arm, fore, wrist = (sk.index(f"b_{side}_{n}") for n in ("arm", "forearm", "wrist"))
        upper = np.linalg.norm(pos[0, fore] - pos[0, arm])
        lower = np.linalg.norm(pos[0, wrist] - pos[0, fore])
        assert 0.2 <= upper <= 0.4 and 0.2 <= lower <= 0.35, (side, upper, lower)  # human bone lengths
        reach = np.linalg.norm(pos[:, wrist] - pos[:, arm], axis=-1)  # shoulder joint to wrist
        assert 0.2 <= reach[0] <= upper + lower + 1e-9
        assert 0.05 <= reach.min() and reach.max() <= upper + lower + 1e-9
    # Rotations are proper and orthonormal.
    np.testing.assert_allclose(np.linalg.det(rot[0]), 1.0, atol=1e-9)


def test_other_skeletons_units_and_height():
    walk = read_bvh(shared_path("other-skeletons", "pymo_walk_120fps.bvh"))
    zeggs = read_bvh(shared_path("other-skeletons", "zeggs_pose_60fps.bvh"))
    assert walk.skeleton.scale == 0.0254  # inches
    assert zeggs.skeleton.scale == 0.01
    assert zeggs.skeleton.rotation_orders[1] == "ZYX"
    assert walk.skeleton.rotation_orders[1] == "XYZ"
    assert walk.translations is None and zeggs.translations is None  # root-only position channels
    for m in (walk, zeggs):
        pos, _ = forward_kinematics(m)
        height = np.ptp(pos[0, :, 1])
        assert 1.2 <= height <= 1.9, height


def test_small_bvh_values_fk_and_end_sites(tmp_path):
    data = np.zeros((2, S.N_CHANNELS))
    data[:, :3] = [10.0, 90.0, -5.0]
    data[1, 3 + 3 + 3 + 3] = 90.0  # LeftArm: first channel (Yrotation) = 90 degrees in frame 1
    motion = read_bvh(S.write(tmp_path / "a.bvh", S.bvh_text(data)), units="cm")
    sk = motion.skeleton
    assert sk.names == S.NAMES
    assert sk.rotation_orders == ["ZXY", "ZYX", "XYZ", "YXZ", "ZXY"]
    assert [p for p, _ in sk.end_sites] == [2, 4]
    np.testing.assert_allclose(sk.end_sites[1][1], [0.10, 0.0, 0.0])
    pos, _ = forward_kinematics(motion)
    np.testing.assert_allclose(pos[0, 0], [0.10, 0.90, -0.05])  # root channels replace its offset
    np.testing.assert_allclose(pos[0, 4], [0.10 + 0.15 + 0.55, 0.90 + 0.20 + 0.40, -0.05], atol=1e-12)
    # Yaw of +90 deg about Y turns the +X forearm to -Z.
    np.testing.assert_allclose(pos[1, 4], [0.10 + 0.15, 0.90 + 0.20 + 0.40, -0.05 - 0.55], atol=1e-12)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_tabs_crlf_and_round_trip_of_arbitrary_angles(tmp_path, newline):
    data = S.frames(6, seed=3)
    data[2, 6:9] = [250.0, -190.0, 359.0]  # outside the canonical Euler ranges
    src = S.write(tmp_path / "a.bvh", S.bvh_text(data), newline)
    motion = read_bvh(src)
    out = tmp_path / "b.bvh"
    write_bvh(motion, out)
    again = read_bvh(out)
    assert_channels_close(motion_to_channels(again), data, motion)


def test_spaces_and_brace_on_name_line_are_accepted(tmp_path):
    text = S.bvh_text().replace("\t", "    ").replace("ROOT Hips\n{", "ROOT Hips {")
    motion = read_bvh(S.write(tmp_path / "a.bvh", text))
    assert motion.skeleton.names == S.NAMES


def test_lower_case_end_site_is_read(tmp_path):
    motion = read_bvh(S.write(tmp_path / "a.bvh", S.bvh_text().replace("End Site", "End site")))
    assert len(motion.skeleton.end_sites) == 2


def test_frame_time_snaps_to_integer_rate(tmp_path):
    text = S.bvh_text().replace("Frame Time: 0.033333", "Frame Time: 0.03333")
    assert read_bvh(S.write(tmp_path / "a.bvh", text)).fps == 30.0
    text = S.bvh_text().replace("Frame Time: 0.033333", "Frame Time: 0.04")
    assert read_bvh(S.write(tmp_path / "b.bvh", text)).fps == 25.0
    text = S.bvh_text().replace("Frame Time: 0.033333", "Frame Time: 0.0123")
    assert read_bvh(S.write(tmp_path / "c.bvh", text)).fps == pytest.approx(1 / 0.0123)


@pytest.mark.parametrize("height,unit", [(1.7, "m"), (170.0, "cm"), (67.0, "in"), (1700.0, "mm")])
def test_detect_units_from_a_standing_figure(height, unit):
    # Root (hips) at half height, a leg down to the floor and a spine up to the head.
    offsets = np.array([[0, height / 2, 0], [0, -height / 2, 0], [0, height / 2, 0]], dtype=float)
    assert detect_units(offsets, np.array([-1, 0, 0])) == unit


@pytest.mark.parametrize("height,unit", [(1.7, "m"), (0.7, "m"), (170.0, "cm"), (70.0, "cm"), (700.0, "mm")])
def test_detect_units_root_on_the_floor_never_guesses_inches(height, unit):
    # TWH-like (root body_world on the floor) or an upper body rigged at the origin.
    offsets = np.array([[0, 0, 0], [0, height / 2, 0], [0, height / 2, 0]], dtype=float)
    assert detect_units(offsets, np.array([-1, 0, 1])) == unit


def test_metres_file_written_back_in_metres(tmp_path):
    hierarchy = S.HIERARCHY
    for cm in ("90.0", "20.0", "50.0", "15.0", "55.0", "10.0", "40.0"):
        hierarchy = hierarchy.replace(f" {cm}", f" {float(cm) / 100:.2f}")
    data = S.frames(3)
    data[:, :3] /= 100.0
    motion = read_bvh(S.write(tmp_path / "m.bvh", S.bvh_text(data, hierarchy=hierarchy)))
    assert motion.skeleton.scale == 1.0
    np.testing.assert_allclose(motion.skeleton.offsets[1], [0.0, 0.20, 0.0])
    np.testing.assert_allclose(motion.root_translation, data[:, :3], atol=1e-6)
    write_bvh(motion, tmp_path / "o.bvh")
    assert "OFFSET 0.00000000 0.20000000 0.00000000" in (tmp_path / "o.bvh").read_text()
    np.testing.assert_allclose(
        read_bvh(tmp_path / "o.bvh").root_translation, motion.root_translation, atol=1e-9
    )
    assert read_bvh(tmp_path / "m.bvh", units="cm").skeleton.scale == 0.01  # explicit override
