"""ToddlerBot on the whole-trajectory plan with balance (retarget/balance.py), on the stretch of twh_sample1
that tipped the plan without balance over: it stands (after the replay widened the margin), keeps clear of
itself, stays within 3 degrees of its no-collision optimum, and the hands come in front of the chest when
the human's do (docs/retarget.md, "ToddlerBot and balance"; the whole clip's figures are there)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from embody.robot import load_robot

#: twh_sample1 frames (30 Hz) around the backward arm swing of frames 255-273 that took the plan without
#: balance over its heels (frame 296). Planned alone from the standing start, this stretch still falls
#: without the replay's wider margin (91.9 degrees with replans: 0) and stands after one replan.
SEGMENT = (200, 330)


def _hand_error(prep, targets, positions) -> float:
    from retarget.report import achieved, term_errors

    e = term_errors(prep.solver, achieved(prep.solver, positions[:, prep.solved]), targets)
    return float(np.mean([e[k]["direction_error_deg"].mean() for k in ("l_hand", "r_hand")]))


@pytest.fixture(scope="module")
def plan():
    """One plan of the segment, shared by the assertions: (spec, trajectory, report, prepared, targets)."""
    from embody.motion import read_bvh
    from retarget import retarget_motion
    from retarget.pipeline import motion_targets, prepare

    spec = load_robot("toddlerbot")
    assert spec.retarget.get("planner", "optimise") == "optimise"
    motion = read_bvh(shared_path("genea2023", "twh_sample1.bvh")).resample(spec.rate_hz).slice(*SEGMENT)
    traj, report = retarget_motion(motion, spec, source="twh_sample1")
    prep = prepare(spec, motion.skeleton, None, "twh_sample1")
    return spec, traj, report, prep, motion_targets(prep, motion)


def test_the_replay_widens_the_margin_and_the_plan_stands_in_validation(plan):
    from sim.validate import validate

    spec, traj, report, _, _ = plan
    replay = report["optimisation"]["balance_replay"]
    assert replay["replans"] >= 1  # the rows alone did not hold it: the replay widened the margin
    assert replay["tilt_frame"] is None and replay["max_tilt_deg"] <= 8.0

    result = validate(spec, traj)
    assert result.passed, [(c.name, c.worst) for c in result.checks if c.hard and not c.passed]
    assert result.check("self_collision").passed and result.check("tilt").worst < 15.0


def test_the_replan_keeps_every_margin_while_balance_presses_the_arm_in(plan):
    """The replan's wider balance margin holds the right shoulder roll link against the torso (frames
    252-256; the clearance moves 7 mm per rad of shoulder roll, so the repair needs 0.2 rad). The repairs'
    linear model held there, so their trust region stays open: every frame and half-way pose keeps its
    margin to CLEAR_TOL. Halved at every cut whatever the model said, the step shrank below what the
    repair needed and the plan ended 1.46 mm inside the margin after all eight repairs."""
    from retarget.optimise import CLEAR_TOL

    spec, traj, report, prep, _ = plan
    assert report["optimisation"]["balance_replay"]["replans"] >= 1
    q = traj.positions[:, prep.solved]
    assert report["optimisation"]["min_clearance_m"] >= -CLEAR_TOL
    assert prep.self_collision().path_clearance(q) >= -CLEAR_TOL  # the report's figure, measured again


def test_the_hands_are_within_3_degrees_of_the_no_collision_optimum(plan):
    from retarget.optimise import OptimiseSettings
    from retarget.pipeline import optimise_targets

    spec, traj, _, prep, targets = plan
    planned = _hand_error(prep, targets, traj.positions)
    _, free, _, _ = optimise_targets(prep, targets, spec.rate_hz, None, OptimiseSettings(collision=False))
    optimum = _hand_error(prep, targets, free)
    assert planned <= optimum + 3.0, (planned, optimum)


def test_the_hands_come_forward_with_the_humans(plan):
    """Where both of the human's hands are well forward (reach vector > 0.45 arm lengths along the frame's
    x), the robot's are too: the plan's come within 0.1 arm lengths of the human's."""
    from retarget.report import achieved

    _, traj, _, prep, targets = plan
    names = [t.name for t in prep.mapping.terms]
    k = [names.index("l_hand"), names.index("r_hand")]
    human = targets[:, k, 0, 0]
    robot = achieved(prep.solver, traj.positions[:, prep.solved])[:, k, 0, 0]
    forward = (human > 0.45).all(axis=1)
    assert forward.sum() >= 15  # frames 209-224 and 265-266
    assert (robot[forward] > human[forward] - 0.1).mean() > 0.95
    assert robot[forward].min() > 0.3
