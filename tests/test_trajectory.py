"""Trajectory files: round trip and every refusal path."""

from __future__ import annotations

import numpy as np
import pytest

from embody.trajectory import Trajectory, TrajectoryError, load_trajectory, save_trajectory


def _traj(T=10):
    return Trajectory(("a", "b"), np.linspace(0, 1, T * 2).reshape(T, 2), 30)


def test_round_trip(tmp_path):
    p = save_trajectory(_traj(), tmp_path / "t.npz")
    back = load_trajectory(p)
    assert back.names == ("a", "b") and back.fps == 30.0
    np.testing.assert_array_equal(back.positions, _traj().positions)
    np.testing.assert_array_equal(back.column("b"), _traj().positions[:, 1])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"positions": np.zeros((0, 2))}, "zero frames"),
        ({"positions": np.zeros((3, 3))}, "2 joint names but positions have 3 columns"),
        ({"names": ("a", "a")}, "duplicate joint names"),
        ({"fps": 0}, "fps must be a positive"),
        ({"positions": np.array([[0.0, 0.0], [0.0, np.nan]])}, "frame 1, joint 'b'"),
    ],
)
def test_bad_arrays_are_refused_by_name(kwargs, message):
    args = {"names": ("a", "b"), "positions": np.zeros((3, 2)), "fps": 30} | kwargs
    with pytest.raises(TrajectoryError, match=message):
        Trajectory(**args).validate("x.npz")


def test_save_never_writes_a_bad_file(tmp_path):
    bad = Trajectory(("a",), np.array([[np.inf]]), 30)
    with pytest.raises(TrajectoryError):
        save_trajectory(bad, tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()


def test_not_an_npz_and_missing_keys(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"RIFF....WAVEfmt ")
    with pytest.raises(TrajectoryError, match="junk.npz: not a readable"):
        load_trajectory(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, names=np.array(["a"]))
    with pytest.raises(TrajectoryError, match="missing positions, fps"):
        load_trajectory(partial)
    with pytest.raises(TrajectoryError, match="no such file"):
        load_trajectory(tmp_path / "absent.npz")
