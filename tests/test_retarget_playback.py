"""Playback settings of the robot's ``retarget:`` section and its profiles (amplitude, smoothing, joint
margin, collision margin): parsed with errors naming the YAML key path (exit 2 through the CLI), and
applied in one place, so offline and online retargeting play the same and keep inside the narrowed
ranges on every frame while validation keeps the real robot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from retarget_helpers import random_motion
from robot_yaml import op3_raw, write_robot

from embody.cli import main
from embody.motion import Motion, save_motion
from embody.robot import load_robot
from retarget import (
    OnlineRetargeter,
    RetargetError,
    describe_playback,
    generated_profile,
    playback_settings,
    retarget_motion,
)
from retarget.pipeline import prepare, retarget_limits, robot_mapping


def write_op3(tmp_path: Path, raw: dict) -> Path:
    return write_robot(tmp_path, raw, "op3.yaml")


def narrowed(spec, margin_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The ranges a margin should leave, computed here from the YAML's numbers (not by the code under
    test): solved joints moved inwards, then cut to the mapping's bounds; held joints unchanged."""
    lower, upper = spec.lower.copy(), spec.upper.copy()
    m = np.radians(margin_deg)
    for j in spec.retarget["joints"]:
        i = spec.index(j)
        lower[i], upper[i] = lower[i] + m, upper[i] - m
    for j, (lo, hi) in spec.retarget.get("bounds", {}).items():
        i = spec.index(j)
        lower[i], upper[i] = max(lower[i], np.radians(lo)), min(upper[i], np.radians(hi))
    return lower, upper


def within(y: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    return bool((y >= lower - 1e-12).all() and (y <= upper + 1e-12).all())


# ------------------------------------------------------------------------------ the shipped files
def test_op3_defaults_are_neutral_and_its_generated_profile_has_the_demo_margins(op3):
    assert playback_settings(op3) == {"profile": None, "amplitude": 1.0, "smoothing_hz": None,
                                      "joint_margin_deg": 0.0, "collision_margin_m": 0.005}
    assert generated_profile(op3) == "generated"
    assert playback_settings(op3, "generated") == {"profile": "generated", "amplitude": 0.75,
                                                   "smoothing_hz": 4.0, "joint_margin_deg": 6.0,
                                                   "collision_margin_m": 0.02}
    assert playback_settings(op3, "none") == playback_settings(op3)
    assert playback_settings(op3, "generated", amplitude=0.5)["amplitude"] == 0.5
    assert describe_playback(playback_settings(op3, "generated")) == (
        "profile generated: amplitude 0.75, smoothing 4 Hz, joints 6 deg inside their limits, collision "
        "margin 2 cm")


def test_poppy_has_no_generated_profile_and_plays_its_section():
    poppy = load_robot("poppy_torso")
    assert generated_profile(poppy) is None
    # amplitude as recorded; 1 degree inside the limits: the plan brakes up to them (poppy_torso.yaml)
    assert playback_settings(poppy)["amplitude"] == 1.0 and playback_settings(poppy)["joint_margin_deg"] == 1


# ------------------------------------------------------------------------------ errors: key paths
def _set(raw: dict, path: str, value) -> None:
    node = raw
    *head, last = path.split(".")
    for k in head:
        node = node.setdefault(k, {})
    node[last] = value


@pytest.mark.parametrize(("key", "value", "message"), [
    ("retarget.amplitude", 1.5, "op3.yaml: retarget.amplitude: 1.5 is out of range (0, 1]"),
    ("retarget.amplitude", "big", "op3.yaml: retarget.amplitude: expected a number, got 'big'"),
    ("retarget.joint_margin_deg", -2, "op3.yaml: retarget.joint_margin_deg: -2 deg is out of range [0, 90)"),
    ("retarget.smoothing_hz", 0, "op3.yaml: retarget.smoothing_hz: 0 Hz is out of range (0, inf)"),
    ("retarget.profiles.generated.amplitude", 0, "op3.yaml: retarget.profiles.generated.amplitude: 0 "
                                                 "is out of range (0, 1]"),
    ("retarget.profiles.generated.smoothing_hz", -4, "retarget.profiles.generated.smoothing_hz: -4 Hz is "
                                                     "out of range (0, inf)"),
    ("retarget.profiles.generated.joint_margin_deg", True, "retarget.profiles.generated.joint_margin_deg: "
                                                           "expected a number, got True"),
    ("retarget.profiles.generated.collision", {"margin": -0.01}, "retarget.profiles.generated.collision."
                                                                 "margin: -0.01 m is out of range [0, inf)"),
    ("retarget.profiles.generated.collision", {"margin": 0.01, "weight": 1}, "retarget.profiles.generated."
                                                 "collision.weight: unknown key (expected one of: margin)"),
    ("retarget.profiles.generated.keep_out", {"margin": 0.04}, "retarget.profiles.generated.keep_out: "
                                                               "replaced by the MJCF's own collision geoms"),
    ("retarget.keep_out", {"bodies": ["body_link"]}, "op3.yaml: retarget.keep_out: replaced by the MJCF's "
                                                     "own collision geoms: delete it"),
    ("retarget.apart", {"distance": 0.04}, "op3.yaml: retarget.apart: replaced by the MJCF's own collision "
                                           "geoms (forearm against forearm is a geom pair)"),
    ("retarget.profiles.generated.iterations", 3, "retarget.profiles.generated.iterations: unknown key "
                                                  "(expected one of: amplitude, collision, joint_margin_deg, "
                                                  "smoothing_hz)"),
    ("retarget.profiles.generated", None, "retarget.profiles.generated: expected a mapping"),
    ("retarget.profiles.none", {"amplitude": 0.5}, "retarget.profiles: 'none' cannot name a profile"),
    ("retarget.profiles", ["generated"], "op3.yaml: retarget.profiles: expected a mapping, got "
                                         "['generated']"),
])
def test_bad_playback_values_name_the_key_path(tmp_path, key, value, message):
    raw = op3_raw()
    _set(raw, key, value)
    spec = load_robot(write_op3(tmp_path, raw))
    for profile in ("generated", None):  # every profile is checked, also when another is played
        with pytest.raises(RetargetError) as exc:
            playback_settings(spec, profile)
        assert message in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(("key", "profile", "message"), [
    # 80 deg from both ends of head_tilt's [-127, 29] leaves nothing (found before any motion)
    ("retarget.profiles.generated.joint_margin_deg", "generated",
     "op3.yaml: retarget.profiles.generated.joint_margin_deg: 80 deg leaves head_tilt no range"),
    ("retarget.joint_margin_deg", None,
     "op3.yaml: retarget.joint_margin_deg: 80 deg leaves head_tilt no range"),
])
def test_a_margin_that_leaves_a_joint_no_range_is_refused_where_played(tmp_path, key, profile, message):
    raw = op3_raw()
    _set(raw, key, 80)
    spec = load_robot(write_op3(tmp_path, raw))
    other = None if profile else "generated"
    assert playback_settings(spec, other)  # where another margin is played, the range is not emptied
    with pytest.raises(RetargetError) as exc:
        playback_settings(spec, profile)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_profile_margin_replaces_the_default_and_keeps_a_pairs_own(tmp_path):
    raw = op3_raw()
    raw["retarget"]["collision"]["pairs"] = [{"bodies": ["l_el_link", "r_el_link"], "margin": 0.003}]
    spec = load_robot(write_op3(tmp_path, raw))
    skeleton = random_motion(0, 3, 0.1, False).skeleton
    for profile, default in ((None, 0.005), ("generated", 0.02)):
        coll = prepare(spec, skeleton, profile=profile).self_collision()
        own = [k for k in range(coll.n_pairs) if set(coll.pair_bodies(k)) == {"l_el_link", "r_el_link"}]
        assert own and np.all(coll.margin[own] == 0.003)
        assert np.all(np.delete(coll.margin, own) == default)


def test_unknown_profile_and_bad_amplitude_override(op3):
    with pytest.raises(RetargetError, match=r"op3.yaml: retarget.profiles: no profile 'gen' "
                                            r"\(profiles: generated\)"):
        playback_settings(op3, "gen")
    with pytest.raises(RetargetError, match=r"--amplitude: 1.2 is out of range \(0, 1\]"):
        playback_settings(op3, "generated", amplitude=1.2)


def _run_bad(args: list[str], capsys) -> str:
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    return err


def test_cli_retarget_profile_errors_exit_2_writing_nothing(tmp_path, capsys):
    src = tmp_path / "m.npz"
    save_motion(random_motion(0, 5, 0.1, False), src)
    out = tmp_path / "never.npz"
    base = ["retarget", str(src), "--robot", "op3", "-o", str(out)]
    assert "no profile 'gen'" in _run_bad([*base, "--profile", "gen"], capsys)
    assert "--amplitude must be in (0, 1], got 0.0" in _run_bad([*base, "--amplitude", "0"], capsys)
    raw = op3_raw()
    raw["retarget"]["profiles"]["generated"]["amplitude"] = 2
    bad = write_op3(tmp_path, raw)
    err = _run_bad(["retarget", str(src), "--robot", str(bad), "-o", str(out)], capsys)
    assert "op3.yaml: retarget.profiles.generated.amplitude: 2 is out of range (0, 1]" in err
    assert not out.exists()


def test_cli_perform_refuses_bad_playback_before_generating(tmp_path, capsys):
    wav, tsv = tmp_path / "s.wav", tmp_path / "s.tsv"
    wav.write_bytes(b"RIFF")
    tsv.write_text("0\t0.5\thello\n")
    # a checkpoint that does not exist: the refusal must come before generation would open it
    base = ["perform", str(wav), "--transcript", str(tsv), "--checkpoint", str(tmp_path / "none.pt"),
            "--port", "sim", "--no-audio"]
    err = _run_bad([*base, "--robot", "op3", "--amplitude", "1.5"], capsys)
    assert "--amplitude must be in (0, 1], got 1.5" in err
    assert "no profile 'calm'" in _run_bad([*base, "--robot", "op3", "--profile", "calm"], capsys)
    raw = op3_raw()
    raw["retarget"]["profiles"]["generated"]["joint_margin_deg"] = "six"
    err = _run_bad([*base, "--robot", str(write_op3(tmp_path, raw))], capsys)
    assert "op3.yaml: retarget.profiles.generated.joint_margin_deg: expected a number, got 'six'" in err


# ------------------------------------------------------------------------------ the settings applied
def test_amplitude_half_feeds_half_the_rotations_offline_and_online(op3):
    motion = random_motion(11, 40, 0.2, True)
    half = Motion(motion.skeleton, motion.fps, motion.root_translation, motion.rotations.copy())
    half.rotations[:, 1:] *= 0.5  # every joint but the root, toward the rest pose
    ref, _ = retarget_motion(half, op3)
    got, report = retarget_motion(motion, op3, amplitude=0.5)
    assert np.array_equal(got.positions, ref.positions)
    assert report["playback"]["amplitude"] == 0.5
    live = OnlineRetargeter(op3, motion.skeleton, amplitude=0.5)
    causal, _ = retarget_motion(half, op3, optimise=False)  # the online path without look-ahead
    assert np.array_equal(np.concatenate([live.push(motion.slice(0, 13)), live.push(motion.slice(13))]),
                          causal.positions)
    full, _ = retarget_motion(motion, op3)
    assert not np.allclose(full.positions, ref.positions)  # the motion was large enough to tell


def test_profile_margins_reach_the_limits_and_the_collision_geoms(op3):
    motion = random_motion(0, 3, 0.1, False)
    plain = prepare(op3, motion.skeleton)
    gen = prepare(op3, motion.skeleton, profile="generated")
    pc, gc = plain.solver.contacts.collision, gen.solver.contacts.collision
    hips = [k for k in range(pc.n_pairs) if {*pc.pair_bodies(k)} == {"r_el_link", "r_hip_pitch_link"}]
    assert len(hips) >= 1 and np.all(pc.margin[hips] == 0.008) and np.all(gc.margin[hips] == 0.008)
    assert np.all(np.delete(pc.margin, hips) == 0.005) and np.all(np.delete(gc.margin, hips) == 0.02)
    lo, hi = narrowed(op3, 6.0)
    assert np.allclose(gen.lower, lo) and np.allclose(gen.upper, hi)
    assert np.allclose(plain.lower, narrowed(op3, 0.0)[0]) and np.allclose(plain.upper, narrowed(op3, 0.0)[1])
    # the elbow's straight bound (a branch choice) is not moved; its servo end is
    i = op3.index("l_el")
    assert np.degrees(gen.upper[i]) == pytest.approx(0.0) and np.degrees(gen.lower[i]) == pytest.approx(-152)
    # held joints keep their standing pose and their servo limits
    held = [op3.index(n) for n in op3.joint_names if n not in op3.retarget["joints"]]
    assert np.array_equal(gen.lower[held], op3.lower[held]) and np.array_equal(gen.hold, plain.hold)
    # the robot itself is not narrowed: validation sees the real limits
    assert np.array_equal(load_robot("op3").lower, op3.lower)
    lo2, hi2 = retarget_limits(op3, robot_mapping(op3, "generated"))
    assert np.array_equal(lo2, gen.lower) and np.array_equal(hi2, gen.upper)


def _margin_robot(tmp_path: Path, margin: float, smoothing=None) -> Path:
    raw = op3_raw()
    raw["retarget"]["profiles"]["wide"] = {"joint_margin_deg": margin, "smoothing_hz": smoothing}
    return write_robot(tmp_path, raw, f"op3_m{margin:g}.yaml")


# Ten examples: each pushes every joint to its limits (big random walks with jumps), so a margin left out
# of either path fails on the first few (a halved margin, or an online limiter 0.1 rad wider, fail it)
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), frames=st.integers(2, 40), margin=st.sampled_from([3.0, 12.0, 30.0]),
       online=st.booleans())
def test_every_retargeted_frame_stays_inside_the_narrowed_ranges(tmp_path_factory, seed, frames, margin,
                                                                  online):
    spec = load_robot(_margin_robot(tmp_path_factory.mktemp("m"), margin))
    motion = random_motion(seed, frames, 0.5, True)  # big random walks with jumps: pushes at every limit
    if online:
        y = OnlineRetargeter(spec, motion.skeleton, profile="wide").push(motion)
    else:
        y = retarget_motion(motion, spec, profile="wide")[0].positions
    lo, hi = narrowed(spec, margin)
    assert within(y, lo, hi)
    v = np.abs(np.diff(y, axis=0)) * spec.rate_hz
    assert (v <= spec.max_velocity * (1 + 1e-9)).all()


def test_the_margin_binds_where_the_motion_reaches_a_limit(tmp_path, op3):
    motion = random_motion(5, 60, 0.5, True)
    lo, hi = narrowed(op3, 12.0)
    plain = retarget_motion(motion, op3)[0].positions
    assert not within(plain, lo, hi)  # without the margin this motion goes where the margin forbids
    spec = load_robot(_margin_robot(tmp_path, 12.0))
    y, report = retarget_motion(motion, spec, profile="wide")
    assert within(y.positions, lo, hi) and report["playback"]["joint_margin_deg"] == 12.0
    on_bound = np.isclose(y.positions, lo) | np.isclose(y.positions, hi)
    assert on_bound.any()  # and it sits on a narrowed bound: the margin did the work


def test_online_equals_offline_with_a_profile(op3):
    motion = random_motion(7, 50, 0.3, True)
    traj, report = retarget_motion(motion, op3, profile="generated", online_smoothing=True)
    live = OnlineRetargeter(op3, motion.skeleton, profile="generated")
    assert live.playback == report["playback"] and report["smoothing"]["mode"] == "causal"
    out = np.concatenate([live.push(motion.slice(s, s + 10)) for s in range(0, 50, 10)])
    assert np.allclose(out, traj.positions, atol=1e-9)
    assert within(out, *narrowed(op3, 6.0))


def test_cli_smooth_and_amplitude_override_the_profile_and_the_report_says_so(tmp_path, capsys):
    src, out, rep = tmp_path / "m.npz", tmp_path / "t.npz", tmp_path / "r.json"
    save_motion(random_motion(2, 20, 0.1, False), src)
    assert main(["retarget", str(src), "--robot", "op3", "-o", str(out), "--report", str(rep),
                 "--profile", "generated", "--amplitude", "0.6", "--smooth", "5"]) == 0
    report = json.loads(rep.read_text())
    assert report["playback"] == {"profile": "generated", "amplitude": 0.6, "smoothing_hz": 5.0,
                                  "joint_margin_deg": 6.0, "collision_margin_m": 0.02}
    assert report["smoothing"]["cutoff_hz"] == 5.0
    text = capsys.readouterr().out
    assert "played with profile generated: amplitude 0.6, smoothing 5 Hz, joints 6 deg inside" in text
    assert main(["retarget", str(src), "--robot", "op3", "-o", str(out), "--report", str(rep)]) == 0
    assert json.loads(rep.read_text())["playback"]["profile"] is None  # human mocap: the section as written
    assert "played with retarget section: amplitude 1, no smoothing" in capsys.readouterr().out
