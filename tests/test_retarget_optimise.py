"""Whole-trajectory optimisation (retarget/optimise.py) and self-collision from the MJCF geoms
(retarget/collision.py): feasible by construction (the causal limiter changes nothing, no limit is ever
passed), collision kept as a constraint, exact distance gradients, and the look-ahead online path close
to the offline one with its latency stated."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import shared_path
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from retarget_helpers import random_motion

from embody.motion import Motion, read_bvh
from embody.robot import load_robot
from retarget import OnlineRetargeter, retarget_motion
from retarget.limits import apply_limits
from retarget.optimise import CLEAR_TOL, OptimiseSettings
from retarget.pipeline import motion_targets, optimise_targets, prepare
from retarget.report import achieved, term_errors


@pytest.fixture(scope="module")
def op3():
    return load_robot("op3")


def _hand_error(prep, targets, positions) -> float:
    e = term_errors(prep.solver, achieved(prep.solver, positions[:, prep.solved]), targets)
    return float(np.mean([e[k]["direction_error_deg"].mean() for k in ("l_hand", "r_hand")]))


def _assert_within(prep, y, fps):
    """Position, velocity and acceleration limits, the first frame from rest."""
    s = prep.solved
    assert (y[:, s] >= prep.lower[s] - 1e-12).all() and (y[:, s] <= prep.upper[s] + 1e-12).all()
    v = np.vstack([np.zeros((1, y.shape[1])), np.diff(y, axis=0)]) * fps
    assert (np.abs(v[1:]) <= prep.max_velocity * (1 + 1e-9)).all()
    a = np.diff(v, axis=0) * fps
    assert (np.abs(a) <= prep.max_acceleration * (1 + 1e-9) + 1e-9).all()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), frames=st.integers(2, 60), amplitude=st.floats(0.0, 0.6),
       jumps=st.booleans())
def test_optimised_path_never_passes_a_limit_and_the_limiter_changes_nothing(op3, seed, frames, amplitude,
                                                                            jumps):
    motion = random_motion(seed, frames, amplitude, jumps)
    prep = prepare(op3, motion.skeleton)
    targets = motion_targets(prep, motion)
    # the optimiser's own output, without the causal limiter after it
    _, planned, _, info = optimise_targets(prep, targets, 30.0, guard=False)
    _assert_within(prep, planned, 30.0)
    limited, _ = apply_limits(planned, prep.lower, prep.upper, prep.max_velocity, prep.max_acceleration, 30.0)
    assert np.abs(limited - planned).max() <= 1e-12
    assert info.limiter_change_rad <= 1e-12


def test_optimisation_beats_the_causal_limiter_on_fast_motion(op3):
    # large, jumping strokes: the causal limiter arrives late; the whole-trajectory plan starts early
    motion = random_motion(11, 90, 0.6, True)
    prep = prepare(op3, motion.skeleton)
    targets = motion_targets(prep, motion)
    causal, _ = retarget_motion(motion, op3, optimise=False)
    planned, report = retarget_motion(motion, op3, costs=True)
    assert _hand_error(prep, targets, planned.positions) < _hand_error(prep, targets, causal.positions) - 1.0
    opt = report["optimisation"]
    assert opt["method"].startswith("whole-trajectory") and opt["solver_status"] == ["Solved"]
    # what the velocity/acceleration limits cost the hands is positive (here: most of the error)
    cost = opt["constraint_cost"]["l_hand"]["velocity"]["direction_error_deg"]
    assert cost > 0.5
    assert set(opt["constraint_cost"]["r_hand"]) == {"velocity", "collision"}


def test_collision_distance_gradients_match_finite_differences(op3):
    prep = prepare(op3, random_motion(0, 2, 0.1, False).skeleton)
    coll = prep.self_collision()
    assert coll.n_pairs > 0
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(200):
        q = rng.uniform(prep.solver.lower, prep.solver.upper)
        p = coll.near(q, 0.02)
        for k, pair in enumerate(p.pair):
            if abs(p.distance[k]) < 2e-3:
                continue  # near touching the closest points jump between features
            eps = 1e-6
            for i in range(len(q)):
                dq = np.zeros_like(q)
                dq[i] = eps
                hi, lo = coll.near(q + dq, 0.5, False), coll.near(q - dq, 0.5, False)
                dh = hi.distance[list(hi.pair).index(pair)]
                dl = lo.distance[list(lo.pair).index(pair)]
                assert p.grad[k, i] == pytest.approx((dh - dl) / (2 * eps), abs=2e-4)
            checked += 1
        if checked >= 10:
            break
    assert checked >= 10


def test_collision_is_a_constraint_from_the_mjcf_geoms():
    """twh_sample2's clasped hands with the per-frame IK's clearance penalty switched off
    (``collision.weight: 0``): the IK puts the forearms into each other and into the torso; the plan
    keeps every geom pair at its margin (to within 1 mm of linearisation), and validation passes. One
    second of the clasp (every frame of it is 2-3 cm past the margin under the IK alone) shows it; more
    frames only cost test time."""
    from sim.validate import format_table, validate

    spec = load_robot("op3")
    spec.retarget["collision"]["weight"] = 0.0
    motion = read_bvh(shared_path("genea2023", "twh_sample2.bvh")).resample(30.0).slice(370, 400)
    prep = prepare(spec, motion.skeleton)
    coll = prep.self_collision()
    targets = motion_targets(prep, motion)
    ideal, _, _, _ = optimise_targets(prep, targets, 30.0)
    assert min(coll.clearance(q) for q in ideal) < -0.01  # the IK alone: 1 cm past the margin
    traj, report = retarget_motion(motion, spec)
    # the report's figure is the plan's own: every pair's distance minus margin, brute force over the
    # frames and the half-way poses, and it keeps the margins (the repairs' tolerance)
    clearance = report["optimisation"]["min_clearance_m"]
    assert clearance == pytest.approx(_brute_clearance(coll, traj.positions[:, prep.solved]), abs=1e-12)
    assert clearance >= -CLEAR_TOL
    checked = validate(spec, traj, source="twh_sample2[370:400]")
    assert checked.check("self_collision").passed, format_table(checked)


def _brute_clearance(coll, Q: np.ndarray, cap: float = 0.05) -> float:
    """Smallest (distance - margin) of every pair at every pose of ``Q`` and half-way between
    neighbours, from ``mj_geomDistance`` alone (no broad phase), at most ``cap``."""
    import mujoco

    fromto = np.empty(6)
    worst = cap
    for q in np.concatenate([Q, 0.5 * (Q[1:] + Q[:-1])]):
        coll.set(q)
        for k in range(coll.n_pairs):
            limit = float(coll.margin[k]) + cap
            d = mujoco.mj_geomDistance(coll.model, coll.data, int(coll.g1[k]), int(coll.g2[k]), limit, fromto)
            worst = min(worst, d - float(coll.margin[k]))
    return worst


def _chunks(motion: Motion, sizes):
    start = 0
    while start < motion.n_frames:
        for size in sizes:
            if start >= motion.n_frames:
                break
            yield motion.slice(start, min(start + size, motion.n_frames))
            start += size


def _online(spec, motion, sizes):
    online = OnlineRetargeter(spec, motion.skeleton, lookahead=20)
    parts = [online.push(c) for c in _chunks(motion, sizes)]
    return online, parts, np.concatenate([*parts, online.flush()])


def test_online_with_look_ahead_beats_the_causal_limiter_and_states_its_latency(op3):
    motion = random_motion(11, 120, 0.6, True)
    online, parts, out = _online(op3, motion, (1, 30, 7, 45))
    assert online.latency_s == pytest.approx(20 / 30) and online.lag_frames == 20
    assert "added latency 667 ms" in online.describe()
    assert parts[0].shape == (0, len(op3.joint_names))  # the first frame waits for its look-ahead
    assert out.shape == (motion.n_frames, len(op3.joint_names))
    prep = online.prep
    _assert_within(prep, out, 30.0)
    targets = motion_targets(prep, motion)
    causal, _ = retarget_motion(motion, op3, optimise=False)
    assert _hand_error(prep, targets, out) < _hand_error(prep, targets, causal.positions)


def test_online_with_look_ahead_is_close_to_offline(op3):
    """Four seconds of twh_sample1 (faster than the OP3's servos): measured online 2.56 degrees of hand
    error, offline 2.83, causal 5.70. Not on the random walk with jumps above, whose hand errors are ~70
    degrees: there the plan's local optimum depends on its linearisation point, and offline (the clip's
    IK, retarget.clip_ik) and online (the per-frame IK) start from different ones (seeds 1, 2, 3, 11:
    offline 4-9 degrees above or below online, either way)."""
    motion = read_bvh(shared_path("genea2023", "twh_sample1.bvh")).slice(120, 240)
    _, _, out = _online(op3, motion, (1, 30, 7, 45))
    prep = prepare(op3, motion.skeleton)
    targets = motion_targets(prep, motion)
    offline, _ = retarget_motion(motion, op3)
    assert abs(_hand_error(prep, targets, out) - _hand_error(prep, targets, offline.positions)) <= 1.5


GENEA_CLIPS = ("twh_sample1", "twh_sample2", "text2motion_happy", "text2motion_waiter", "welcome")


@pytest.mark.slow
@pytest.mark.parametrize("clip", GENEA_CLIPS)
def test_online_with_look_ahead_is_within_1_5_degrees_of_offline_on_the_genea_samples(op3, clip):
    """Issue 16's online figure on every GENEA sample (OP3, 20 frames of look-ahead, the server's
    chunks of 30): the hands within 1.5 degrees of the offline plan (report metric; measured: within
    0.01 on all five), and the streamed path within the limits and through validation."""
    from embody.trajectory import Trajectory
    from sim.validate import format_table, validate

    motion = read_bvh(shared_path("genea2023", f"{clip}.bvh")).resample(30.0)
    online = OnlineRetargeter(op3, motion.skeleton, lookahead=20)
    parts = [online.push(c) for c in _chunks(motion, (30,))]
    out = np.concatenate([*parts, online.flush()])
    prep = online.prep
    _assert_within(prep, out, 30.0)
    targets = motion_targets(prep, motion)
    offline, _ = retarget_motion(motion, op3)
    assert abs(_hand_error(prep, targets, out) - _hand_error(prep, targets, offline.positions)) <= 1.5
    report = validate(op3, Trajectory(tuple(prep.names), out, 30.0), source=f"{clip} online")
    assert report.passed, format_table(report)


def test_online_without_look_ahead_is_the_causal_limiter(op3):
    online = OnlineRetargeter(op3, random_motion(0, 2, 0.1, False).skeleton)
    assert online.latency_s == 0.0 and "no added latency" in online.describe()
    assert online.flush().shape == (0, len(op3.joint_names))


def test_a_causal_planner_robot_plays_the_causal_limiter_online_too(op3):
    """``planner: causal`` (ToddlerBot: the plan tips it over) holds for the live path as well: the
    look-ahead the server offers is not taken, and ``describe()`` says why."""
    spec = load_robot("op3")
    spec.retarget["planner"] = "causal"
    motion = random_motion(3, 40, 0.5, True)
    online = OnlineRetargeter(spec, motion.skeleton, lookahead=12)
    assert online.lookahead == 0 and online.latency_s == 0.0
    assert "causal limiter (the robot's retarget.planner is causal), no added latency" in online.describe()
    out = online.push(motion)
    assert out.shape == (motion.n_frames, len(spec.joint_names)) and online.flush().shape[0] == 0
    causal, _ = retarget_motion(motion, op3, optimise=False)
    assert np.array_equal(out, causal.positions)


def test_smoothing_is_kept_by_the_plan(op3):
    # seed 5: a motion whose plan keeps its margins (seed 4 put the left elbow 4.8 cm into the body for
    # 55 frames, a contact neither the plan's repairs nor the earlier fixed trust region clear: its jerk
    # measured the repairs, 0.78 of the plain plan's before the halved trust region, 0.93 after)
    motion = random_motion(5, 60, 0.4, True)
    traj, report = retarget_motion(motion, op3, smoothing_hz=4.0)
    plain, _ = retarget_motion(motion, op3)
    jerk = report["jerk"]["joints_rms_rad_s3"]["result"]
    assert jerk < 0.9 * _rms_jerk(plain.positions)  # measured 0.75 (tracking the raw targets: 1.0)
    assert report["optimisation"]["limiter_change_rad"] <= 1e-12


def _rms_jerk(y: np.ndarray) -> float:
    j = np.diff(y, n=3, axis=0) * 30.0**3
    return float(np.sqrt(np.mean(np.sum(j**2, axis=1))))


def test_settings_switches_drop_a_constraint(op3):
    motion = random_motion(11, 60, 0.6, True)
    prep = prepare(op3, motion.skeleton)
    targets = motion_targets(prep, motion)
    _, free, _, _ = optimise_targets(prep, targets, 30.0, None, OptimiseSettings(velocity=False), guard=False)
    v = np.abs(np.diff(free, axis=0)) * 30.0
    assert (v > prep.max_velocity * 1.01).any()  # without the rows the IK's jumps come back


def test_planner_causal_in_the_section_gives_the_limiter(tmp_path):
    from robot_yaml import op3_raw, write_robot

    raw = op3_raw()
    raw["retarget"]["planner"] = "causal"
    spec = load_robot(write_robot(tmp_path, raw))
    motion = random_motion(11, 30, 0.6, True)
    traj, report = retarget_motion(motion, spec)
    assert report["optimisation"] == {"method": "causal limiter"}
    causal, _ = retarget_motion(motion, load_robot("op3"), optimise=False)
    assert np.array_equal(traj.positions, causal.positions)
    raw["retarget"]["planner"] = "optimize"
    from retarget import RetargetError

    with pytest.raises(RetargetError, match="retarget.planner: .optimize. is not one of .optimise."):
        retarget_motion(motion, load_robot(write_robot(tmp_path, raw)))


@pytest.fixture(scope="module", params=["op3", "poppy_torso", "toddlerbot"])
def any_prep(request):
    spec = load_robot(request.param)
    return prepare(spec, random_motion(0, 2, 0.1, False).skeleton)


def test_point_jacobians_are_mujocos(any_prep):
    """``RobotKinematics.jac_points`` (joint axes x anchor offsets) gives ``mj_jac``'s columns."""
    import mujoco

    kin = any_prep.solver.kin
    rng = np.random.default_rng(2)
    which = np.arange(len(kin.point_names))
    buf = np.zeros((3, kin.model.nv))
    for _ in range(5):
        kin.set(rng.uniform(any_prep.solver.lower, any_prep.solver.upper))
        P = kin.points()
        J = kin.jac_points(P, which)
        mujoco.mj_comPos(kin.model, kin.data)
        for i in which:
            mujoco.mj_jac(kin.model, kin.data, buf, None, P[i], int(kin.point_body[i]))
            np.testing.assert_allclose(J[i], buf[:, kin.dadr], atol=1e-12)


def test_window_residuals_are_the_per_frame_ones(any_prep):
    """The optimisation's batched linearisation computes exactly ``Solver.residuals`` per frame (Poppy:
    a moving frame and two orientation terms; poses near the identity and near half a turn)."""
    from retarget.batched import WindowResiduals

    solver = any_prep.solver
    rng = np.random.default_rng(3)
    Q = rng.uniform(solver.lower, solver.upper, (40, len(any_prep.solved)))
    targets = achieved(solver, rng.uniform(solver.lower, solver.upper, Q.shape))
    targets[:3] = achieved(solver, Q[:3])  # orientation residual ~0 (log near the identity)
    r, J = WindowResiduals(solver)(Q, targets)
    for t in range(len(Q)):
        r1, J1 = solver.residuals(Q[t], targets[t], contacts=False)
        np.testing.assert_allclose(r[t], r1, atol=1e-12)
        np.testing.assert_allclose(J[t], J1, atol=1e-12)


def test_log_so3_many_is_log_so3_also_near_zero_and_half_a_turn():
    from scipy.spatial.transform import Rotation

    from retarget.batched import log_so3_many
    from retarget.solver import log_so3

    rng = np.random.default_rng(4)
    axes = rng.normal(size=(30, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([rng.uniform(0, np.pi, 10), rng.uniform(0, 1e-7, 10),
                             np.pi - rng.uniform(0, 1e-5, 10)])
    R = Rotation.from_rotvec(axes * angles[:, None]).as_matrix()
    got = log_so3_many(R)
    for t in range(len(R)):
        np.testing.assert_allclose(got[t], log_so3(R[t]), atol=1e-12)


def test_near_many_is_near_per_frame(any_prep):
    coll = any_prep.self_collision()
    rng = np.random.default_rng(6)
    Q = rng.uniform(any_prep.solver.lower, any_prep.solver.upper, (60, len(any_prep.solved)))
    frames, p = coll.near_many(Q, 0.03)
    assert len(frames) > 20
    for t in range(len(Q)):
        one = coll.near(Q[t], 0.03)
        sel = frames == t
        assert np.array_equal(one.pair, p.pair[sel])
        np.testing.assert_array_equal(one.distance, p.distance[sel])
        np.testing.assert_allclose(one.grad, p.grad[sel], atol=1e-15)


def test_near_many_finds_what_mj_geom_distance_finds_on_every_pair(any_prep):
    """The broad phase (bounding spheres, then bounding capsules) drops no pair that MuJoCo's distance
    puts within reach: ``near_many`` against ``mj_geomDistance`` on every pair at every pose."""
    import mujoco

    coll = any_prep.self_collision()
    Q = np.random.default_rng(7).uniform(any_prep.solver.lower, any_prep.solver.upper,
                                         (80, len(any_prep.solved)))
    fromto = np.empty(6)
    for reach in (0.0, 0.03):
        frames, p = coll.near_many(Q, reach, with_grad=False)
        for t in range(len(Q)):
            coll.set(Q[t])
            want = {}
            for k in range(coll.n_pairs):
                limit = float(coll.margin[k] + reach)
                g1, g2 = int(coll.g1[k]), int(coll.g2[k])
                d = mujoco.mj_geomDistance(coll.model, coll.data, g1, g2, limit, fromto)
                if d < limit:
                    want[k] = d
            sel = frames == t
            assert dict(zip(p.pair[sel].tolist(), p.distance[sel].tolist(), strict=True)) == want


def test_the_clearance_pairs_are_validations_which_are_mujocos(any_prep):
    """One pair filter: the retargeter keeps a clearance on exactly the pairs validation collides
    (``candidate_pairs``) that the solved joints move relative to each other, and those are the pairs
    MuJoCo's own collision lets touch: with a 1 m margin on every geom, ``mj_collision`` reports robot
    pairs only from them, and every one of them but pairs with a box (MuJoCo's box-box and box-capsule
    routines report no contact some cm apart, whatever the margin). Fixed-base Poppy: its base, welded
    to the world, and its child the spine are a pair (MuJoCo's parent/child filter spares the world's
    welds)."""
    import mujoco

    from sim.checks.collision import candidate_pairs

    coll = any_prep.self_collision()
    m = coll.model
    pairs = candidate_pairs(m, -1)
    moved = [(g1, g2) for g1, g2 in pairs
             if (coll.moved[m.geom_bodyid[g1]] != coll.moved[m.geom_bodyid[g2]]).any()]
    assert list(zip(coll.g1.tolist(), coll.g2.tolist(), strict=True)) == moved
    wide = copy.copy(m)
    wide.geom_margin[:] = 1.0
    d = mujoco.MjData(wide)
    d.qpos[:] = coll.data.qpos
    mujoco.mj_kinematics(wide, d)
    mujoco.mj_collision(wide, d)
    seen = {tuple(sorted((int(a), int(b)))) for a, b in zip(d.contact.geom1, d.contact.geom2, strict=True)
            if m.geom_bodyid[a] and m.geom_bodyid[b]}
    assert seen <= set(pairs)
    box = mujoco.mjtGeom.mjGEOM_BOX
    assert all(box in (m.geom_type[a], m.geom_type[b]) for a, b in set(pairs) - seen)
    bodies = {(int(m.geom_bodyid[a]), int(m.geom_bodyid[b])) for a, b in seen}
    fixed = [(int(m.body_parentid[c]), c) for c in range(1, m.nbody)
             if m.body_weldid[c] and m.body_parentid[c] and not m.body_weldid[m.body_parentid[c]]]
    fixed = [(p, c) for p, c in fixed if p in m.geom_bodyid and c in m.geom_bodyid]
    assert bool(fixed) == (any_prep.spec.name == "poppy_torso")  # the one fixed-base robot here
    for parent, child in fixed:  # a child of a body welded to the world (Poppy's spine on its base)
        assert (parent, child) in bodies or (child, parent) in bodies
        assert any({int(m.geom_bodyid[a]), int(m.geom_bodyid[b])} == {parent, child} for a, b in moved)


def test_segment_distance_is_the_closest_approach_of_two_segments():
    from retarget.collision import _segment_distance

    rng = np.random.default_rng(8)
    p, q, u, v = (rng.normal(size=(400, 3)) for _ in range(4))
    u[:50] = 0.0  # points
    v[50:100] = 0.0
    v[100:150] = 0.5 * u[100:150]  # parallel
    got = _segment_distance(p, u, q, v)
    s = np.linspace(0.0, 1.0, 801)
    for i in range(len(p)):
        a, b = p[i] + s[:, None] * u[i], q[i] + s[:, None] * v[i]
        grid = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)).min()
        assert grid - 3e-3 * (np.linalg.norm(u[i]) + np.linalg.norm(v[i])) - 1e-12 <= got[i] <= grid + 1e-12


def test_the_plan_repairs_a_step_that_carries_box_geoms_into_each_other():
    """The plan keeps its margins by itself, whatever the IK's own clearance: ToddlerBot's twh_sample2
    (hands clasped at the chest) from the IK without its collision penalties (wrists 5.7 cm past the
    margin). With a fixed 0.25 rad trust region the repairs stepped past the box distances'
    linearisation (edges and faces trading places) and back, and left the wrist roll links 4 mm inside
    each other (9.1 mm past the 5 mm margin); halving it at every repair keeps every frame and half-way
    pose at its margin to CLEAR_TOL, and the causal limiter changes nothing."""
    from retarget.optimise import TrajectoryOptimiser
    from retarget.pipeline import FrameStepper

    spec = load_robot("toddlerbot")
    motion = read_bvh(shared_path("genea2023", "twh_sample2.bvh")).resample(spec.rate_hz).slice(0, 240)
    prep = prepare(spec, motion.skeleton)
    coll = prep.self_collision()
    targets = motion_targets(prep, motion)
    prep.solver.contacts = None  # the IK without its clearance penalties: a linearisation point in contact
    stepper = FrameStepper(prep, spec.rate_hz, None)
    ideal = np.array([stepper.ideal(t) for t in targets])
    assert min(coll.clearance(q) for q in ideal) < -0.05
    q, _ = TrajectoryOptimiser(prep, spec.rate_hz, coll, OptimiseSettings(balance=False)).run(targets, ideal)
    assert min(coll.clearance(x) for x in q) > -CLEAR_TOL
    assert min(coll.clearance(x) for x in 0.5 * (q[1:] + q[:-1])) > -CLEAR_TOL
    full = np.repeat(prep.hold[None], len(q), axis=0)
    full[:, prep.solved] = q
    limited, _ = apply_limits(full, prep.lower, prep.upper, prep.max_velocity, prep.max_acceleration,
                              spec.rate_hz)
    assert np.abs(limited - full).max() < 1e-9


def test_the_plan_keeps_its_margins_half_way_between_frames():
    """ToddlerBot's twh_sample2 at its end: the left wrist box turns over its edge beside the torso between
    two frames that both keep the margin; without the half-way rows the pose half-way was 6 mm past the
    5 mm margin (validation checks those poses: 1.3 mm of penetration). With them every half-way pose
    keeps the margin to CLEAR_TOL, as the frames do."""

    spec = load_robot("toddlerbot")
    motion = read_bvh(shared_path("genea2023", "twh_sample2.bvh")).resample(spec.rate_hz).slice(860, 920)
    prep = prepare(spec, motion.skeleton)
    coll = prep.self_collision()
    _, final, _, _ = optimise_targets(prep, motion_targets(prep, motion), spec.rate_hz,
                                      settings=OptimiseSettings(balance=False))
    q = final[:, prep.solved]
    assert min(coll.clearance(x) for x in q) > -CLEAR_TOL
    assert min(coll.clearance(x) for x in 0.5 * (q[1:] + q[:-1])) > -CLEAR_TOL
