"""ToddlerBot on the whole-trajectory plan with balance (retarget/balance.py): twh_sample1 stands, keeps
clear of itself, stays within 3 degrees of its no-collision optimum, and the hands come in front of the
chest when the human's do (docs/retarget.md, "ToddlerBot and balance")."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from embody.robot import load_robot


def _hand_error(prep, targets, positions) -> float:
    from retarget.report import achieved, term_errors

    e = term_errors(prep.solver, achieved(prep.solver, positions[:, prep.solved]), targets)
    return float(np.mean([e[k]["direction_error_deg"].mean() for k in ("l_hand", "r_hand")]))


@pytest.mark.slow
def test_twh_sample1_plan_stands_keeps_clear_and_brings_the_hands_forward():
    from embody.motion import read_bvh
    from retarget import retarget_motion
    from retarget.optimise import OptimiseSettings
    from retarget.pipeline import motion_targets, optimise_targets, prepare
    from retarget.report import achieved
    from sim.validate import validate

    spec = load_robot("toddlerbot")
    assert spec.retarget.get("planner", "optimise") == "optimise"
    motion = read_bvh(shared_path("genea2023", "twh_sample1.bvh"))
    traj, report = retarget_motion(motion, spec, source="twh_sample1")
    replay = report["optimisation"]["balance_replay"]
    assert replay["replans"] >= 1  # the rows alone did not hold it: the replay widened the margin
    assert replay["tilt_frame"] is None and replay["max_tilt_deg"] <= 8.0

    result = validate(spec, traj)
    assert result.passed, [(c.name, c.worst) for c in result.checks if c.hard and not c.passed]
    assert result.check("self_collision").passed and result.check("tilt").worst < 15.0

    prep = prepare(spec, motion.resample(spec.rate_hz).skeleton, None, "twh_sample1")
    targets = motion_targets(prep, motion.resample(spec.rate_hz))
    planned = _hand_error(prep, targets, traj.positions)
    _, free, _, _ = optimise_targets(prep, targets, spec.rate_hz, None, OptimiseSettings(collision=False))
    optimum = _hand_error(prep, targets, free)
    assert planned <= optimum + 3.0, (planned, optimum)

    # Where both of the human's hands are well forward (reach vector > 0.45 arm lengths along the
    # frame's x), the robot's are too: the plan's come within 0.1 arm lengths of the human's.
    names = [t.name for t in prep.mapping.terms]
    k = [names.index("l_hand"), names.index("r_hand")]
    human = targets[:, k, 0, 0]
    robot = achieved(prep.solver, traj.positions[:, prep.solved])[:, k, 0, 0]
    forward = (human > 0.45).all(axis=1)
    assert forward.sum() > 30
    assert (robot[forward] > human[forward] - 0.1).mean() > 0.95
    assert robot[forward].min() > 0.3
