"""Balance as a constraint of the plan (retarget/balance.py): the centre-of-mass rows' gradient against
finite differences, the support polygon of the soles, the bound holding on the optimised plan, and the
``retarget.balance`` section's checks naming the key path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from retarget_helpers import random_motion

from embody.robot import load_robot
from retarget.balance import Balance, BalanceSettings, CentreOfMass, parse_balance
from retarget.errors import RetargetError
from retarget.optimise import OptimiseSettings, TrajectoryOptimiser
from retarget.pipeline import FrameStepper, motion_targets, prepare, robot_mapping


@pytest.fixture(scope="module")
def toddlerbot():
    return load_robot("toddlerbot")


@pytest.fixture(scope="module")
def com_model(toddlerbot):
    mp = robot_mapping(toddlerbot)
    pose = toddlerbot.pose()
    return CentreOfMass(toddlerbot.mjcf, list(mp.joints), dict(pose), "toddlerbot.yaml: retarget"), mp, pose


def test_support_polygon_is_the_soles_around_the_standing_centre_of_mass(com_model):
    com, mp, pose = com_model
    poly = com.polygon
    # both feet (ank_roll links at y = +-37 mm) inside, the robot's standing centre of mass inside
    feet = [b for b in range(com.model.nbody) if com.model.body(b).name.endswith("ank_roll_link")]
    assert len(feet) == 2
    for b in feet:
        xy = com.data.xpos[b][:2]
        assert (com.edges[:, :2] @ xy + com.edges[:, 2] < 0).all()
    assert poly[:, 1].max() > 0.04 and poly[:, 1].min() < -0.04  # spans both feet
    q = np.array([pose[j] for j in mp.joints])
    assert 0.03 < com.inside(q) < 0.1


def test_centre_of_mass_jacobian_and_rows_match_finite_differences(com_model):
    com, mp, pose = com_model
    rng = np.random.default_rng(3)
    q0 = np.array([pose[j] for j in mp.joints]) + rng.normal(0.0, 0.4, len(mp.joints))
    c0, J = com.com(q0)
    eps = 1e-6
    fd = np.column_stack([(com.com(q0 + eps * e)[0] - com.com(q0 - eps * e)[0]) / (2 * eps)
                          for e in np.eye(len(q0))])
    assert np.abs(J - fd).max() < 1e-7
    assert np.abs(J).max() > 1e-3  # the arms do move the centre of mass
    # each row, at a nearby pose, predicts the true (inside distance - margin) to second order
    margin = 0.05
    (frames, grads), lo = com.rows(q0[None], np.array([margin]))
    assert len(lo) and (frames == 0).all()
    dq = rng.normal(0.0, 1e-3, len(q0))
    c1, _ = com.com(q0 + dq)
    true = []
    for g, low in zip(grads, lo, strict=True):
        # which edge: the one whose normal makes this gradient
        k = int(np.argmin([np.abs(-(e[:2] @ J) - g).max() for e in com.edges]))
        a, b = com.edges[k, :2], com.edges[k, 2]
        true.append(-(a @ c1 + b) - margin)  # >= 0 when the bound holds
        assert abs((g @ (q0 + dq) - low) - true[-1]) < 1e-5


def _prep_with(spec, motion, settings: BalanceSettings | None):
    prep = prepare(spec, motion.skeleton)
    return replace(prep, mapping=replace(prep.mapping, balance=settings))


def test_the_bound_holds_on_the_plan_and_binds(toddlerbot):
    motion = random_motion(11, 20, 0.25, False)
    margin = 0.052  # the standing centre of mass is 55.6 mm inside the heels: little room to swing
    base = _prep_with(toddlerbot, motion, None)
    targets = motion_targets(base, motion)
    st = FrameStepper(base, 30.0, None)  # the per-frame IK: the plan's linearisation point
    q_init = np.array([st.ideal(targets[t]) for t in range(len(targets))])
    free, _ = TrajectoryOptimiser(base, 30.0, base.self_collision()).run(targets, q_init)
    com = CentreOfMass(toddlerbot.mjcf, list(base.mapping.joints),
                       dict(zip(base.names, base.hold, strict=True)), "t")
    free_inside = np.array([com.inside(q) for q in free])
    assert free_inside.min() < margin - 0.003  # without the rows the plan leaves the margin

    prep = _prep_with(toddlerbot, motion, BalanceSettings(margin=margin))
    opt = TrajectoryOptimiser(prep, 30.0, prep.self_collision())
    assert isinstance(opt.balance, Balance)
    planned, info = opt.run(targets, q_init)
    inside = np.array([com.inside(q) for q in planned])
    assert info.balance_rows > 0
    assert inside.min() >= margin - 1e-3  # linearised rows, re-linearised: within a millimetre


def test_a_replan_keeps_the_windows_before_the_widened_margin_and_equals_a_whole_replan(toddlerbot):
    """The replay's replans solve again only the windows whose frames (tail included) reach the first
    frame whose margin it widened; the rest are the earlier plan's, and the result is the whole replan's."""
    motion = random_motion(11, 28, 0.25, False)
    prep = _prep_with(toddlerbot, motion, BalanceSettings(margin=0.03))
    targets = motion_targets(prep, motion)
    st = FrameStepper(prep, 30.0, None)
    q_init = np.array([st.ideal(targets[t]) for t in range(len(targets))])
    # windows of 10 frames from 0, 7, 14, 21, each with an 11-frame tail (no collision rows: cheaper)
    opt = TrajectoryOptimiser(prep, 30.0, None, OptimiseSettings(window=10, overlap=3))
    assert opt.tail == 11
    first, info = opt.run(targets, q_init)
    changed = 22  # window 0 ends (0 + 10 + 11) before it, window 1 (7 + 10 + 11) reaches it with its tail
    opt.balance.extra = np.zeros(len(targets))
    opt.balance.extra[changed:] = 0.025
    whole, whole_info = opt.run(targets, q_init)
    assert np.abs(whole[7:] - first[7:]).max() > 1e-3  # the wider margin does change the plan
    solves = info.qp_solves
    again, again_info = opt.run(targets, q_init, reuse=(first, changed, info))
    assert again_info is info  # the record adds the replan's solves
    assert np.array_equal(again, whole) and np.array_equal(again[:7], first[:7])
    assert 0 < info.qp_solves - solves < whole_info.qp_solves


def _write_robot(tmp_path, balance) -> str:
    spec = load_robot("toddlerbot")
    raw = yaml.safe_load(spec.path.read_text())
    raw["mjcf"] = str(spec.mjcf)
    raw["retarget"]["balance"] = balance
    path = tmp_path / "tb.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def test_a_typo_in_the_balance_section_names_the_key_path():
    with pytest.raises(RetargetError) as exc:
        parse_balance({"margn": 0.02}, "tb.yaml")
    assert "tb.yaml: retarget.balance.margn: unknown key (did you mean 'margin'?" in str(exc.value)
    with pytest.raises(RetargetError, match=r"retarget\.balance\.margin: .*-0\.01"):
        parse_balance({"margin": -0.01}, "tb.yaml")
    with pytest.raises(RetargetError, match=r"retarget\.balance\.tilt_deg"):
        parse_balance({"tilt_deg": "steep"}, "tb.yaml")
    with pytest.raises(RetargetError, match=r"retarget\.balance: expected a mapping"):
        parse_balance(0.02, "tb.yaml")
    assert parse_balance(None, "tb.yaml") is None
    assert parse_balance({}, "tb.yaml") == BalanceSettings()


def test_the_cli_refuses_a_balance_typo_with_one_line(tmp_path, capsys):
    from embody.cli import main

    robot = _write_robot(tmp_path, {"margin": 0.02, "tilt_dg": 8})
    code = main(["retarget", str(tmp_path / "none.bvh"), "--robot", robot, "-o", str(tmp_path / "t.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and "retarget.balance.tilt_dg" in err[0]


def test_a_balance_that_replays_the_plan_keeps_the_live_path_causal(toddlerbot):
    """The replay needs the whole plan; with a 20-frame look-ahead and the rows alone ToddlerBot tipped
    over on twh_sample1 (93.5 deg), so its live path plays the causal limiter, and says why."""
    from retarget import OnlineRetargeter

    motion = random_motion(0, 2, 0.1, False)
    online = OnlineRetargeter(toddlerbot, motion.skeleton, lookahead=20)
    assert online.lookahead == 0 and online.latency_s == 0.0
    assert "causal limiter (the robot's retarget.balance replays the whole plan)" in online.describe()
    # the rows alone (no tilt_deg) do run online
    spec = load_robot("toddlerbot")
    spec.retarget["balance"] = {"margin": 0.04}
    assert OnlineRetargeter(spec, motion.skeleton, lookahead=20).lookahead == 20


def test_the_report_says_what_balance_cost():
    from retarget import retarget_motion

    spec = load_robot("toddlerbot")
    spec.retarget["balance"] = {"margin": 0.052}
    motion = random_motion(11, 12, 0.25, False)
    _, report = retarget_motion(motion, spec, costs=True)
    opt = report["optimisation"]
    assert opt["balance_rows"] > 0 and opt["balance_replay"] is None  # rows only: no tilt_deg
    cost = opt["constraint_cost"]["l_hand"]
    assert set(cost) == {"velocity", "collision", "balance"}
    # 52 mm of 55.6 leaves the arms little room: keeping the centre of mass in costs the hands
    assert cost["balance"]["direction_error_deg"] + opt["constraint_cost"]["r_hand"]["balance"][
        "direction_error_deg"] > 0.0


def test_balance_on_a_fixed_base_is_refused_naming_the_section():
    from retarget import retarget_motion

    spec = load_robot("poppy_torso")
    spec.retarget["balance"] = {"margin": 0.02}
    with pytest.raises(RetargetError, match=r"poppy_torso\.yaml: retarget\.balance: the robot's base is "):
        retarget_motion(random_motion(1, 5, 0.1, False), spec)
