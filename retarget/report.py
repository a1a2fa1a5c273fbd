"""Quality report: how well the robot reproduces each mapped term, before and after the limits.

Every term of the mapping is reported (weights included), so a lab can see what its choice of
weights costs: for reach terms the direction error of the vector (degrees) and the reach error
(fraction of arm length), for direction terms the angle, for orientation terms the rotation angle
between target and achieved. "Before limits" is the IK path the trajectory starts from, within the
joint limits and with self-collision a penalty (offline the clip's IK, ``retarget.clip_ik``; online and
on the causal path the per-frame IK); "after limits" is the trajectory actually written (velocity,
acceleration, braking, smoothing): the whole-trajectory optimisation's offline, the causal limiter's
online. ``optimisation`` says how it was planned and, on request, what each constraint cost per term
(the mean error with every constraint minus the mean error with that one dropped: what a lab gives up
to the servos' speed, to collision).
"""

from __future__ import annotations

import numpy as np

from retarget.optimise import QP_SOLVER
from retarget.solver import Solver, log_so3


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return {"mean": float(np.mean(x)), "p95": float(np.percentile(x, 95)), "max": float(np.max(x))}


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    cos = (a * b).sum(-1) / np.maximum(na * nb, 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def achieved(solver: Solver, Q: np.ndarray) -> np.ndarray:
    """(T, n_terms, 3, 3) what the robot does at solved-joint positions ``Q`` (T, n_solved), in the
    layout of the targets: reach vectors as a fraction of the robot's chain length, unit directions,
    rotations in the frame."""
    kin, vec = solver.kin, solver.vec
    out = np.zeros((Q.shape[0], solver.n_terms, 3, 3))
    for t in range(Q.shape[0]):
        kin.set(Q[t])
        if len(vec.rows):
            P = kin.points()
            W = np.einsum("kji,kj->ki", kin.rots(vec.frame), P[vec.b] - P[vec.a])
            norm = np.linalg.norm(W, axis=1)
            out[t, vec.rows, 0] = W / np.where(vec.is_reach, vec.length, np.maximum(norm, 1e-12))[:, None]
        for o in solver.orient:
            out[t, o.row] = kin.rot(o.frame).T @ kin.rot(o.body)
    return out


def term_errors(solver: Solver, got: np.ndarray, targets: np.ndarray) -> dict:
    """Per term name: {metric: (T,) errors}."""
    out = {}
    for k, term in enumerate(solver.mapping.terms):
        if term.kind == "orientation":
            ang = [np.degrees(np.linalg.norm(log_so3(got[t, k] @ targets[t, k].T))) for t in range(len(got))]
            out[term.name] = {"orientation_error_deg": np.array(ang)}
            continue
        g, h = got[:, k, 0], targets[:, k, 0]
        errs = {"direction_error_deg": _angle(g, h)}
        if term.kind == "reach":
            errs["reach_error"] = np.abs(np.linalg.norm(g, axis=1) - np.linalg.norm(h, axis=1))
        out[term.name] = errs
    return out


def _jerk_rms(x: np.ndarray, fps: float) -> float:
    if x.shape[0] < 4:
        return 0.0
    j = np.diff(x, n=3, axis=0) * fps**3
    return float(np.sqrt(np.mean(np.sum(j.reshape(j.shape[0], -1) ** 2, axis=1))))


def quality_report(prep, targets: np.ndarray, ideal: np.ndarray, final: np.ndarray, active: np.ndarray,
                   fps: float) -> dict:
    """The report's figures for one retargeted clip (JSON-ready)."""
    solver = prep.solver
    solved = prep.solved
    before = term_errors(solver, achieved(solver, ideal), targets)
    got_after = achieved(solver, final[:, solved])
    after = term_errors(solver, got_after, targets)
    terms = {}
    for term in prep.mapping.terms:
        terms[term.name] = {
            "kind": term.kind,
            "weight": term.weight,
            "before_limits": {m: _stats(v) for m, v in before[term.name].items()},
            "after_limits": {m: _stats(v) for m, v in after[term.name].items()},
        }
    names = prep.names
    tol = 1e-6
    on_limit = (final <= prep.lower + tol) | (final >= prep.upper - tol)
    per_joint = {}
    for i in solved:
        per_joint[names[i]] = {"on_position_limit": float(on_limit[:, i].mean()),
                               "limiter_active": float(active[:, i].mean())}
    dt = 1.0 / fps
    vel = np.abs(np.diff(final, axis=0)) / dt if final.shape[0] > 1 else np.zeros((1, final.shape[1]))
    acc = np.abs(np.diff(final, n=2, axis=0)) / dt**2 if final.shape[0] > 2 else np.zeros((1, final.shape[1]))
    reach_rows = [k for k, t in enumerate(prep.mapping.terms) if t.kind == "reach"]
    jerk = {
        "joints_rms_rad_s3": {"ideal": _jerk_rms(ideal, fps), "result": _jerk_rms(final[:, solved], fps)},
    }
    if reach_rows:
        jerk["hands_rms_arm_lengths_s3"] = {
            "human": _jerk_rms(targets[:, reach_rows, 0], fps),
            "robot": _jerk_rms(got_after[:, reach_rows, 0], fps),
        }
    return {
        "terms": terms,
        "limits": {
            "frames_on_position_limit": float(on_limit[:, solved].any(axis=1).mean()),
            "frames_limiter_active": float(active[:, solved].any(axis=1).mean()),
            "max_velocity_ratio": float((vel / prep.max_velocity).max()),
            "max_acceleration_ratio": float((acc / prep.max_acceleration).max()),
            "per_joint": per_joint,
        },
        "jerk": jerk,
    }


def keypoint_figures(prep, motion, positions: np.ndarray, keypoint_mjcf, frame_body: str,
                     sites: dict[str, str], side_chains: dict[str, tuple[str, str, str]]) -> dict:
    """Measure a trajectory on an independent keypoint model (e.g. OP3 with BODY_25 sites).

    ``positions`` (T, n) in the robot's joint order; joints are set by name on ``keypoint_mjcf``.
    ``sites``: semantic name -> site name; ``side_chains``: label -> (shoulder, elbow, wrist) semantic
    names. Returns per label the shoulder-to-wrist direction error (deg), reach error (fraction of
    arm length) and upper-arm direction error (deg), against the human in the same body frame.
    """
    import mujoco

    from embody.motion import forward_kinematics
    from retarget.calibration import body_basis
    from retarget.solver import load_kinematic_model
    from retarget.targets import frame_rotations

    model = load_kinematic_model(keypoint_mjcf)
    data = mujoco.MjData(model)
    names = prep.names
    qadr = []
    for i, n in enumerate(names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
        if jid >= 0:
            qadr.append((i, int(model.jnt_qposadr[jid])))
    sid = {k: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, v) for k, v in sites.items()}
    fb = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame_body)
    T = positions.shape[0]
    robot = {k: np.zeros((T, 3)) for k in sites}
    for t in range(T):
        data.qpos[:] = model.qpos0
        for i, a in qadr:
            data.qpos[a] = positions[t, i]
        mujoco.mj_kinematics(model, data)
        R = data.xmat[fb].reshape(3, 3)
        for k, s in sid.items():
            robot[k][t] = R.T @ (data.site_xpos[s] - data.xpos[fb])
    # robot axes of the keypoint model's frame body = the mapping's frame axes
    rb = body_basis(prep.mapping.frame_forward, prep.mapping.frame_up, "forward")
    hp, hr = forward_kinematics(motion)
    Rf = frame_rotations(prep.mapping.human_frame or prep.skmap.frame, prep.human, hr)
    M = rb @ prep.human.calibration.basis.T
    idx = prep.human.index
    rest = prep.human.calibration.rest_positions

    def human_vec(a, b):
        return np.einsum("tji,tj->ti", Rf, hp[:, idx[b]] - hp[:, idx[a]]) @ M.T

    out = {}
    for label, (sh, el, wr) in side_chains.items():
        zero_len = None
        data.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, data)
        zero = {k: data.site_xpos[sid[k]].copy() for k in (sh, el, wr)}
        zero_len = np.linalg.norm(zero[el] - zero[sh]) + np.linalg.norm(zero[wr] - zero[el])
        h_len = np.linalg.norm(rest[idx[el]] - rest[idx[sh]]) + np.linalg.norm(rest[idx[wr]] - rest[idx[el]])
        rh, hh = robot[wr] - robot[sh], human_vec(sh, wr)
        ru, hu = robot[el] - robot[sh], human_vec(sh, el)
        reach = np.abs(np.linalg.norm(rh, axis=1) / zero_len - np.linalg.norm(hh, axis=1) / h_len)
        out[label] = {
            "hand_direction_error_deg": _stats(_angle(rh, hh)),
            "reach_error": _stats(reach),
            "upper_arm_direction_error_deg": _stats(_angle(ru, hu)),
        }
    return out


def optimisation_record(info, min_clearance_m: float | None = None) -> dict:
    """The report's ``optimisation``: how the trajectory was planned (``info``: an ``OptimiseInfo``, or
    None for the causal limiter) and ``min_clearance_m``, the returned plan's smallest (distance -
    margin) over its frames and half-way poses (``SelfCollision.path_clearance``)."""
    if info is None:
        return {"method": "causal limiter"}
    return {
        "method": f"whole-trajectory sequential QP ({QP_SOLVER})",
        "qp_solves": info.qp_solves,
        "collision_rows": info.collision_rows,
        "balance_rows": info.balance_rows,
        "balance_replay": info.balance,
        "min_clearance_m": min_clearance_m,
        "solver_status": sorted(set(info.statuses)),
        "limiter_change_rad": info.limiter_change_rad,
    }


def constraint_costs(prep, targets: np.ndarray, final: np.ndarray, without: dict[str, np.ndarray]) -> dict:
    """Per term and metric: mean error of ``final`` minus that of each ``without[name]`` trajectory
    (the same optimisation with constraint ``name`` dropped), i.e. what that constraint cost."""
    solver, s = prep.solver, prep.solved
    base = term_errors(solver, achieved(solver, final[:, s]), targets)
    out: dict = {}
    for name, traj in without.items():
        other = term_errors(solver, achieved(solver, traj[:, s]), targets)
        for term, metrics in base.items():
            out.setdefault(term, {})[name] = {m: float(np.mean(v) - np.mean(other[term][m]))
                                              for m, v in metrics.items()}
    return out
