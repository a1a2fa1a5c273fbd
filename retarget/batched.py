"""The solver's weighted term residuals and Jacobians for many poses at once (a window of frames).

Why: the whole-trajectory optimisation linearises every frame of a window at once; per frame the
kinematics is MuJoCo's (``mj_kinematics``, a few microseconds), but the Python and the small numpy
operations around it cost tens of microseconds a call. Here MuJoCo runs per frame and only copies out
the body poses and joint axes; everything after it is one numpy expression over all frames.

Point Jacobians come from the joint axes and anchors MuJoCo computed: a hinge's column at a point
``p`` is ``axis x (p - anchor)``, a slide's is its axis, for the joints that move the point's body;
that is what ``mj_jac`` returns for those columns (checked against it in tests/test_retarget_optimise.py).
"""

from __future__ import annotations

import math

import numpy as np

from retarget.solver import Solver, log_so3


def pose_states(mj, model, data, qadr: np.ndarray, Q: np.ndarray, jids: np.ndarray):
    """``mj_kinematics`` at each row of ``Q`` (solved joints at ``qadr``, every other qpos as it is in
    ``data``): body positions (W, nbody, 3), rotations (W, nbody, 3, 3), and the world axes and anchors
    (W, len(jids), 3) of joints ``jids``."""
    W = Q.shape[0]
    xpos = np.empty((W, model.nbody, 3))
    xmat = np.empty((W, model.nbody, 9))
    axis = np.empty((W, len(jids), 3))
    anchor = np.empty((W, len(jids), 3))
    qpos = data.qpos
    for t in range(W):
        qpos[qadr] = Q[t]
        mj.mj_kinematics(model, data)
        xpos[t] = data.xpos
        xmat[t] = data.xmat
        axis[t] = data.xaxis[jids]
        anchor[t] = data.xanchor[jids]
    return xpos, xmat.reshape(W, model.nbody, 3, 3), axis, anchor


def point_jacobians(P: np.ndarray, axis: np.ndarray, anchor: np.ndarray, moves: np.ndarray,
                    hinge: np.ndarray) -> np.ndarray:
    """(W, k, 3, n) translational Jacobians of points ``P`` (W, k, 3) in the solved joints, whose world
    ``axis``/``anchor`` are (W, n, 3); ``moves`` (k, n) or (W, k, n): joint i moves point p's body;
    ``hinge`` (n,)."""
    d = P[:, :, None, :] - anchor[:, None, :, :]  # (W, k, n, 3)
    a = axis[:, None, :, :]
    J = np.stack([a[..., 1] * d[..., 2] - a[..., 2] * d[..., 1],
                  a[..., 2] * d[..., 0] - a[..., 0] * d[..., 2],
                  a[..., 0] * d[..., 1] - a[..., 1] * d[..., 0]], axis=-2)  # (W, k, 3, n)
    J *= (moves & hinge).astype(np.float64)[..., None, :]
    if not hinge.all():
        J += np.swapaxes(a, -1, -2) * (moves & ~hinge).astype(np.float64)[..., None, :]
    return J


def log_so3_many(R: np.ndarray) -> np.ndarray:
    """(W, 3) rotation vectors of (W, 3, 3) rotations: the closed form where it is well conditioned,
    ``solver.log_so3`` (exact near 0 and pi) for the rest."""
    cos = np.clip((R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0) * 0.5, -1.0, 1.0)
    angle = np.arccos(cos)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    odd = (angle < 1e-6) | (math.pi - angle < 1e-4)
    f = np.where(odd, 0.0, angle / (2.0 * np.sin(np.where(odd, 1.0, angle))))
    out = w * f[:, None]
    for t in np.nonzero(odd)[0]:
        out[t] = log_so3(R[t])
    return out


class WindowResiduals:
    """``Solver.residuals(q, targets, contacts=False)`` for every frame of a window at once."""

    def __init__(self, solver: Solver):
        self.solver = solver
        kin = solver.kin
        self.kin = kin
        vec = solver.vec
        self.moves = kin.anc[kin.point_body[vec.jac_points]] if len(vec.rows) else None
        self.frame_moves = kin.anc[vec.frame] & kin.hinge[None, :] if len(vec.rows) else None

    def __call__(self, Q: np.ndarray, targets: np.ndarray, with_jac: bool = True):
        """(W, n_solved) poses, (W, n_terms, 3, 3) targets -> residuals (W, m) and Jacobians (W, m, n)."""
        solver, kin, vec = self.solver, self.kin, self.solver.vec
        W, n = Q.shape
        xpos, xmat, axis, anchor = pose_states(kin._mj, kin.model, kin.data, kin.qadr, Q, kin.jids)
        kin._key = None  # the model's data now holds the window's last pose, not the cached one
        r = np.empty((W, solver.n_terms, 3))
        J = np.empty((W, solver.n_terms, 3, n)) if with_jac else None
        if len(vec.rows):
            R = xmat[:, kin.point_body]  # (W, k, 3, 3)
            P = xpos[:, kin.point_body] + (R @ kin.point_local[None, :, :, None])[..., 0]
            V = P[:, vec.b] - P[:, vec.a]  # (W, kv, 3) world
            Rf = xmat[:, vec.frame]  # (W, kv, 3, 3)
            Wv = np.einsum("tkji,tkj->tki", Rf, V)  # frame coordinates
            norm = np.maximum(np.sqrt((Wv * Wv).sum(-1)), 1e-9)
            scale = np.where(vec.is_reach[None, :], vec.inv_length[None, :], 1.0 / norm)
            U = Wv * scale[..., None]
            r[:, vec.rows] = vec.sqrt_w[None, :, None] * (U - targets[:, vec.rows, 0])
            if with_jac:
                JP = point_jacobians(P[:, vec.jac_points], axis, anchor, self.moves, kin.hinge)
                dV = JP[:, vec.b_pos] - JP[:, vec.a_pos]  # (W, kv, 3, n)
                if vec.moving_frame:
                    Jf = (axis[:, None, :, :] * self.frame_moves[None, :, :, None]).transpose(0, 1, 3, 2)
                    dV = dV + np.cross(V[..., None], Jf, axis=2)
                dW = np.swapaxes(Rf, -1, -2) @ dV
                if vec.any_direction:
                    d = vec.direction_rows
                    u = Wv[:, d] / norm[:, d, None]
                    dWd = dW[:, d]
                    dW[:, d] = dWd - u[..., None] * (u[:, :, None, :] @ dWd)
                J[:, vec.rows] = (vec.sqrt_w[None, :] * scale)[..., None, None] * dW
        for o in solver.orient:
            Rf = xmat[:, o.frame]
            RfT = np.swapaxes(Rf, -1, -2)
            rel = RfT @ xmat[:, o.body] @ np.swapaxes(targets[:, o.row], -1, -2)
            r[:, o.row] = o.sqrt_w * log_so3_many(rel)
            if with_jac:
                Jw = axis * o.body_mask[None, :, :]  # (W, n, 3)
                if o.frame_mask is not None:
                    Jw = Jw - axis * o.frame_mask[None, :, :]
                J[:, o.row] = o.sqrt_w * (RfT @ np.swapaxes(Jw, -1, -2))
        m = 3 * solver.n_terms
        return r.reshape(W, m), (J.reshape(W, m, n) if with_jac else None)
