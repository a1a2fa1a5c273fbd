"""Solver and mapping units: MuJoCo Jacobians vs finite differences, bounds, calibration, bad mappings."""

from __future__ import annotations

import numpy as np
import pytest
from retarget_helpers import twh_like_skeleton

from embody.robot import load_robot
from retarget.errors import RetargetError
from retarget.mapping import SkeletonMap, parse_axis, parse_mapping
from retarget.pipeline import prepare
from retarget.solver import log_so3


@pytest.fixture(scope="module", params=["op3", "poppy_torso"])
def prep(request):
    # Both robots ship a retarget section with orientation terms: losing either is a failure, never a skip.
    spec = load_robot(request.param)
    assert spec.retarget, f"{request.param}.yaml lost its retarget: section"
    return prepare(spec, twh_like_skeleton())


def test_point_jacobians_match_finite_differences(prep):
    solver = prep.solver
    rng = np.random.default_rng(0)
    targets = np.zeros((solver.n_terms, 3, 3))
    targets[:] = np.eye(3)
    vec_rows = solver.vec.rows
    for _ in range(3):
        q = rng.uniform(solver.lower, solver.upper)
        _, J = solver.residuals(q, targets)
        eps = 1e-6
        Jn = np.zeros_like(J)
        for i in range(len(q)):
            dq = np.zeros_like(q)
            dq[i] = eps
            plus = solver.residuals(q + dq, targets, False)[0]
            minus = solver.residuals(q - dq, targets, False)[0]
            Jn[:, i] = (plus - minus) / (2 * eps)
        rows = np.concatenate([np.arange(3 * k, 3 * k + 3) for k in vec_rows])
        assert np.allclose(J[rows], Jn[rows], atol=1e-6)


def test_orientation_jacobian_is_exact_at_the_target(prep):
    # At the optimum (rotation error zero) the rotation-vector Jacobian is exact; away from it, it is
    # the usual first-order approximation, which only changes the step, not the optimum.
    solver = prep.solver
    assert solver.orient, "the shipped mapping lost its orientation terms (head, and Poppy's torso)"
    q = (solver.lower + solver.upper) / 2
    solver.kin.set(q)
    targets = np.zeros((solver.n_terms, 3, 3))
    targets[:] = np.eye(3)
    for o in solver.orient:
        targets[o.row] = solver.kin.rot(o.frame).T @ solver.kin.rot(o.body)
    _, J = solver.residuals(q, targets)
    eps = 1e-6
    for o in solver.orient:
        rows = slice(3 * o.row, 3 * o.row + 3)
        for i in range(len(q)):
            dq = np.zeros_like(q)
            dq[i] = eps
            plus = solver.residuals(q + dq, targets, False)[0]
            minus = solver.residuals(q - dq, targets, False)[0]
            num = (plus - minus) / (2 * eps)
            assert np.allclose(J[rows, i], num[rows], atol=1e-6)


def test_solve_respects_bounds_and_reaches_a_reachable_pose(prep):
    solver = prep.solver
    rng = np.random.default_rng(1)
    q_true = rng.uniform(solver.lower, solver.upper)
    coll = prep.self_collision()
    while coll.clearance(q_true) < 0.005:  # a pose clear of the body's geoms by a margin's worth more
        q_true = rng.uniform(solver.lower, solver.upper)
    # targets that the robot itself produces at q_true: reachable exactly
    from retarget.report import achieved

    targets = achieved(solver, q_true[None])[0]
    # from a start within 0.15 rad (the warm start of a 30 fps stream): converges onto the pose
    start = np.clip(q_true + rng.uniform(-0.15, 0.15, len(q_true)), solver.lower, solver.upper)
    q = solver.solve(targets, start, iterations=300, tol=1e-12, continuity=False)
    assert (q >= solver.lower).all() and (q <= solver.upper).all()
    r, _ = solver.residuals(q, targets, False)
    assert np.linalg.norm(r[: 3 * solver.n_terms]) < 0.05
    narrow_lo, narrow_hi = solver.lower + 0.1 * (solver.upper - solver.lower), solver.upper - 0.4 * (
        solver.upper - solver.lower)
    q2 = solver.solve(targets, solver.rest, narrow_lo, narrow_hi, iterations=50)
    assert (q2 >= narrow_lo).all() and (q2 <= narrow_hi).all()


def test_log_so3_round_trips_including_near_pi():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(2)
    for angle in (0.0, 1e-8, 0.3, 2.0, np.pi - 1e-6, np.pi):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = Rotation.from_rotvec(axis * angle).as_matrix()
        back = Rotation.from_rotvec(log_so3(R)).as_matrix()
        assert np.allclose(back, R, atol=1e-6)


def test_body_frame_maps_human_axes_to_robot_axes(prep):
    # TWH: left +X, up +Y, forward +Z  ->  the robot frame's left, up, forward.
    from retarget.calibration import body_basis

    M = prep.human.M
    rb = body_basis(prep.mapping.frame_forward, prep.mapping.frame_up, "forward")
    assert np.allclose(M @ [1.0, 0.0, 0.0], rb[:, 1], atol=1e-9)  # left
    assert np.allclose(M @ [0.0, 1.0, 0.0], rb[:, 2], atol=1e-9)  # up
    assert np.allclose(M @ [0.0, 0.0, 1.0], rb[:, 0], atol=1e-9)  # forward


def test_bad_mappings_name_the_entry():
    spec = load_robot("op3")
    joints = list(spec.joint_names)
    good = dict(spec.retarget)
    with pytest.raises(RetargetError, match="retarget.joints: 'nope'"):
        parse_mapping({**good, "joints": [*good["joints"], "nope"]}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match="terms.l_hand: point 'l_palm'"):
        terms = dict(good["terms"])
        terms["l_hand"] = {**terms["l_hand"], "to": "l_palm"}
        parse_mapping({**good, "terms": terms}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match=r"terms.x.kind: 'wiggle' is not one of 'reach', 'direction'"):
        parse_mapping({**good, "terms": {"x": {"kind": "wiggle"}}}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match="section missing or empty"):
        parse_mapping({}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match="perpendicular"):
        bad_frame = {"body": "body_link", "forward": "+x", "up": "+x"}
        parse_mapping({**good, "frame": bad_frame}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match="bounds.l_el"):
        parse_mapping({**good, "bounds": {"l_el": [10, -10]}}, "op3.yaml", joints)
    with pytest.raises(RetargetError, match="axis"):
        parse_axis("+w", "here")


def test_skeleton_files_resolve_and_name_missing_bones():
    twh = SkeletonMap.load("twh")
    zeggs = SkeletonMap.load("zeggs")
    assert twh.bones["l_wrist"] == "b_l_wrist" and zeggs.bones["l_wrist"] == "LeftHand"
    with pytest.raises(RetargetError, match=r"no joint 'b_l_wrist' \(the 'l_wrist' bone"):
        twh.resolve(["b_root"], ["l_wrist"], "clip.bvh")
    with pytest.raises(RetargetError, match="no such skeleton mapping"):
        SkeletonMap.load("nonexistent")


def test_clearance_penalties_have_exact_jacobians_and_descend():
    """The IK's self-collision rows are the MJCF geom pairs inside their margin (``SelfCollision``), with
    Jacobians that match finite differences, and a step taken while they are active never raises the
    objective."""
    spec = load_robot("op3")
    solver = prepare(spec, twh_like_skeleton()).solver
    assert solver.contacts is not None and solver.contacts.collision.n_pairs > 50
    rng = np.random.default_rng(3)
    targets = np.zeros((solver.n_terms, 3, 3))
    targets[:] = np.eye(3)
    checked = 0
    for _ in range(100):
        q = rng.uniform(solver.lower, solver.upper)
        r, J = solver.residuals(q, targets)
        if len(r) == 3 * solver.n_terms:
            continue  # clear of the body: no penalty rows
        near = solver.contacts.collision.near(q, 0.0)
        rows = r[3 * solver.n_terms:]
        assert np.allclose(rows, solver.contacts.sqrt_w * (near.margin - near.distance))
        eps = 1e-7
        for i in range(len(q)):
            dq = np.zeros_like(q)
            dq[i] = eps
            plus = solver.residuals(q + dq, targets, False)[0]
            minus = solver.residuals(q - dq, targets, False)[0]
            if len(plus) == len(minus) == len(r):  # the same penalties active on both sides
                rows = slice(3 * solver.n_terms, None)  # the penalty rows
                assert np.allclose(J[rows, i], ((plus - minus) / (2 * eps))[rows], atol=1e-5)
        checked += 1
        # and an LM step taken while penalties are active never raises the objective (backtracking)
        from retarget.report import achieved

        own = achieved(solver, q[None])[0]
        wp = solver.mapping.posture_weight

        def objective(x, own=own, wp=wp):
            rr, _ = solver.residuals(x, own, False)
            return rr @ rr + wp * np.sum((x - solver.rest) ** 2)

        assert objective(solver.solve(own, q, iterations=1, continuity=False)) <= objective(q) + 1e-12
        if checked == 12:  # a dozen postures with contacts (74 of the 100 drawn have some) cover the rows
            break
    assert checked == 12
