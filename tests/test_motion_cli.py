"""``embody info``, ``convert`` and ``fk`` on real files."""

from __future__ import annotations

import json

import numpy as np
import test_motion_samples as S

from embody.cli import main
from embody.motion import forward_kinematics, read_bvh
from embody.motion.bvh import motion_to_channels


def test_info_json_twh_sample2(shared_file, capsys):
    path = shared_file("genea2023", "twh_sample2.bvh")
    assert main(["info", "--json", str(path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 941 and info["fps"] == 30 and info["joints"] == 83
    assert info["root"] == "body_world" and info["kind"] == "bvh"
    assert abs(info["duration_s"] - 941 / 30) < 1e-9


def test_info_text(shared_file, capsys):
    # in-process (test_cli.py and test_motion_bad_input.py run `python -m embody` as a real process)
    path = shared_file("other-skeletons", "zeggs_pose_60fps.bvh")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "frames: 5" in out and "fps: 60" in out and "root: Hips" in out


def test_info_describes_a_trajectory(tmp_path, capsys):
    from embody.trajectory import Trajectory, save_trajectory

    save_trajectory(Trajectory(("a", "b"), np.zeros((90, 2)), 30.0), tmp_path / "t.npz")
    assert main(["info", "--json", str(tmp_path / "t.npz")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "trajectory" and info["frames"] == 90 and info["joints"] == 2
    assert info["root"] is None and info["duration_s"] == 3.0


def test_bad_trajectory_is_exit_2(tmp_path, capsys):
    np.savez(tmp_path / "t.npz", names=np.array(["a"]), positions=np.full((3, 1), np.nan), fps=30.0)
    assert main(["info", str(tmp_path / "t.npz")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_convert_bvh_npz_bvh_is_lossless(shared_file, tmp_path, capsys):
    src = shared_file("genea2023", "welcome.bvh")
    assert main(["convert", str(src), str(tmp_path / "m.npz")]) == 0
    assert main(["convert", str(tmp_path / "m.npz"), str(tmp_path / "back.bvh")]) == 0
    a, b = read_bvh(src), read_bvh(tmp_path / "back.bvh")
    assert b.skeleton.names == a.skeleton.names
    np.testing.assert_allclose(motion_to_channels(b), motion_to_channels(a), atol=1e-6)
    assert main(["info", "--json", str(tmp_path / "m.npz")]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["kind"] == "motion"


def test_convert_refuses_other_output_types(tmp_path, capsys):
    src = S.write(tmp_path / "a.bvh", S.bvh_text())
    assert main(["convert", str(src), str(tmp_path / "a.json")]) == 2
    assert "expected .bvh or .npz" in capsys.readouterr().err


def test_fk_writes_names_parents_positions_fps(shared_file, tmp_path):
    src = shared_file("genea2023", "text2motion_waiter.bvh")
    out = tmp_path / "sub" / "fk.npz"
    assert main(["fk", str(src), "-o", str(out)]) == 0
    with np.load(out) as d:
        motion = read_bvh(src)
        assert list(d["names"]) == motion.skeleton.names
        np.testing.assert_array_equal(d["parents"], motion.skeleton.parents)
        assert d["positions"].shape == (125, 83, 3) and float(d["fps"]) == 30.0
        np.testing.assert_allclose(d["positions"], forward_kinematics(motion)[0])


def test_help_lists_motion_commands(capsys):
    try:
        main(["--help"])
    except SystemExit:
        pass
    out = capsys.readouterr().out
    for cmd in ("info", "convert", "fk"):
        assert f"    {cmd} " in out
