"""Whole-trajectory retargeting: the per-frame objective over many frames at once, the servo limits and
self-collision as hard constraints (sequential QP, banded in time).

Why: the causal limiter (``limits``) sees one frame at a time, so a fast stroke starts late and arrives
late; with the clip (or a look-ahead) known, the robot can start early and arrive on time. The
per-frame IK (``solver``) gives the linearisation point; each SQP iteration minimises, over frames
``t`` of a window,

    sum_t |r_t + J_t (q_t - qbar_t)|^2 + w_posture |q_t - rest|^2 + w_continuity |q_t - q_{t-1}|^2
        + damping |q_t - qbar_t|^2

(``r``, ``J``: the solver's weighted term residuals and Jacobian at ``qbar``, Gauss-Newton) subject to

    lower <= q_t <= upper,  |q_t - q_{t-1}| <= v_max dt,  |q_{t+1} - 2 q_t + q_{t-1}| <= a_max dt^2,
    d_p(qbar_t) + grad d_p(qbar_t) (q_t - qbar_t) >= margin_p   (each geom pair p near contact)

then re-linearises at the result. Position, velocity and acceleration rows are exact (linear), so every
iterate keeps the limits; each limit is tightened by ``SLACK`` so the solver's tolerance never crosses
one and the causal limiter, run on the result, changes nothing. Frames after the end of a window
(``tail``: as many as it takes to stop from full speed) hold the last target and carry the same
constraints, so the window always ends where the robot can still stop inside its limits and clear of
itself. Windows overlap; each starts from the two frames the previous one fixed.

QP solver: Clarabel (interior point, sparse; pypi ``clarabel``), chosen by measurement over OSQP and
proxsuite on these problems (docs/retarget.md): it reaches 1e-8 feasibility where OSQP's first-order
iterations stop at ~1e-4 (too loose for a hard limit), at the same or lower cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from retarget.balance import balance_for
from retarget.collision import SelfCollision

#: Relative tightening of the velocity and acceleration limits (and absolute, rad, of the position
#: limits): far above the QP's 1e-8 tolerance, far below anything a servo notices.
SLACK = 1e-5
#: Collision pairs closer than margin + REACH (m) at the linearisation point get a constraint row.
REACH = 0.03
#: A plan may cut a collision margin by this much (m) before another SQP iteration is run.
CLEAR_TOL = 5e-4
#: Cost per metre of a collision row's slack (exact penalty: with every row satisfiable the optimum has
#: no slack; where the linearisation from a deep contact leaves none, the least intrusion wins instead
#: of no solution).
SLACK_COST = 1e5
#: Trust region (rad) around the linearisation point after the first iteration: where distances and
#: terms are linearised, steps stay where the linear model holds.
TRUST = 0.25


@dataclass(frozen=True)
class OptimiseSettings:
    """How the whole-trajectory optimisation runs; the defaults are the measured ones (docs/retarget.md)."""

    window: int = 240  # frames per QP
    overlap: int = 40  # frames of a window that the next one solves again
    iterations: int = 2  # SQP iterations (re-linearisations) per window
    max_iterations: int = 5  # more while a plan still cuts a collision margin by over CLEAR_TOL
    velocity: bool = True  # constraint switches, for the report's "what each constraint cost"
    collision: bool = True
    balance: bool = True  # the robot's retarget.balance, where it has one


@dataclass
class OptimiseInfo:
    """What the optimisation did: QP solves, collision rows, the closest approach, solver status."""

    qp_solves: int = 0
    collision_rows: int = 0
    balance_rows: int = 0
    balance: dict | None = None  # the balance replay loop's record (retarget.balance.plan_balanced)
    min_clearance_m: float = math.inf  # worst (distance - margin) seen at any linearisation point (m)
    statuses: list[str] = field(default_factory=list)
    limiter_change_rad: float = 0.0  # what the causal limiter changed afterwards (0: feasible as planned)


def _block_diagonal(blocks: np.ndarray, offset: int) -> sp.csr_matrix:
    """(W, n, n) dense blocks on the diagonal after ``offset`` empty rows/columns, built from index arrays
    at once (``scipy.sparse.block_diag`` makes one sparse matrix per block: a third of a window's QP
    assembly time, measured)."""
    W, n, _ = blocks.shape
    base = offset + n * np.arange(W)[:, None, None]
    rows = np.broadcast_to(base + np.arange(n)[None, :, None], blocks.shape)
    cols = np.broadcast_to(base + np.arange(n)[None, None, :], blocks.shape)
    N = offset + W * n
    return sp.csr_matrix((blocks.reshape(-1), (rows.reshape(-1), cols.reshape(-1))), shape=(N, N))


class TrajectoryOptimiser:
    """Sequential QP over windows of frames for one prepared robot + skeleton (``pipeline.Prepared``)."""

    def __init__(self, prep, fps: float, collision: SelfCollision | None,
                 settings: OptimiseSettings | None = None):
        self.prep = prep
        self.solver = prep.solver
        self.collision = collision
        self.settings = settings or OptimiseSettings()
        s = prep.solved
        dt = 1.0 / float(fps)
        self.n = len(s)
        self.lower = prep.lower[s] + SLACK
        self.upper = prep.upper[s] - SLACK
        self.vstep = prep.max_velocity[s] * dt * (1.0 - SLACK)
        self.h = prep.max_acceleration[s] * dt * dt * (1.0 - SLACK)
        self.tail = int(math.ceil(float((self.vstep / self.h).max()))) + 2
        # None unless the robot's retarget section has `balance` (and the settings keep it)
        self.balance = balance_for(prep) if self.settings.balance else None

    # ------------------------------------------------------------------ one window
    def _linearise(self, targets: np.ndarray, qbar: np.ndarray, n_real: int):
        """Per frame: Hessian block and linear term of the Gauss-Newton cost at ``qbar`` (frames beyond
        ``n_real`` are the tail: only damping towards their point)."""
        mp, solver = self.prep.mapping, self.solver
        W, n = qbar.shape
        reg = mp.posture_weight + mp.damping
        H = np.zeros((W, n, n))
        g = np.zeros((W, n))
        eye = np.eye(n)
        for t in range(W):
            if t < n_real:
                r, J = solver.residuals(qbar[t], targets[t], contacts=False)
                H[t] = J.T @ J + reg * eye
                g[t] = J.T @ (r - J @ qbar[t]) - mp.posture_weight * solver.rest - mp.damping * qbar[t]
            else:
                H[t] = 1e-2 * eye
                g[t] = -1e-2 * qbar[t]
        return H, g

    def _collision_rows(self, qbar: np.ndarray, info: OptimiseInfo):
        """Linearised clearance rows at ``qbar`` for the pairs near contact, and the worst clearance."""
        frames, grads, lo, worst = [], [], [], np.inf
        for t in range(qbar.shape[0]):
            p = self.collision.near(qbar[t], REACH)
            if not len(p.pair):
                continue
            worst = min(worst, float((p.distance - p.margin).min()))
            frames.append(np.full(len(p.pair), t))
            grads.append(p.grad)
            lo.append(p.margin - p.distance + p.grad @ qbar[t])
        info.min_clearance_m = min(info.min_clearance_m, worst)
        if not frames:
            return (np.zeros(0, dtype=np.int64), np.zeros((0, self.n))), np.zeros(0), worst
        return (np.concatenate(frames), np.concatenate(grads)), np.concatenate(lo), worst

    def _clearance(self, qbar: np.ndarray, info: OptimiseInfo) -> float:
        """The worst (distance - margin) over the frames of ``qbar`` for the pairs within reach, without
        gradients (the check whether another iteration is needed)."""
        worst = np.inf
        for t in range(qbar.shape[0]):
            p = self.collision.near(qbar[t], REACH, with_grad=False)
            if len(p.pair):
                worst = min(worst, float((p.distance - p.margin).min()))
        info.min_clearance_m = min(info.min_clearance_m, worst)
        return worst

    def _qp(self, H, g, prev: np.ndarray | None, box_lo: np.ndarray, box_hi: np.ndarray, coll_rows, coll_lo,
            info: OptimiseInfo) -> np.ndarray:
        """Solve one window's QP. Variables: the fixed frames ``prev`` (equality rows), then the W free
        ones with bounds ``box_lo``/``box_hi`` (W, n); ``coll_rows`` = (frame (K,), gradient (K, n)) of the
        clearance rows, ``coll_lo`` (K,) their lower bounds."""
        import clarabel

        W, n = g.shape
        F = 0 if prev is None else len(prev)
        if F:
            box_lo = np.concatenate([prev - 1.0, box_lo])
            box_hi = np.concatenate([prev + 1.0, box_hi])
        N = (F + W) * n
        wc = self.prep.mapping.continuity_weight
        # Cost: 1/2 x^T P x + c^T x over all frames (fixed frames carry none).
        P = _block_diagonal(2.0 * H, F * n)
        c = np.concatenate([np.zeros(F * n), 2.0 * g.reshape(-1)])
        if wc > 0 and F + W > 1:
            D = sp.diags([-np.ones(N - n), np.ones(N - n)], [0, n], shape=(N - n, N), format="csr")
            if F:
                D = D[(F - 1) * n:]  # continuity only from the last fixed frame on
            P = P + 2.0 * wc * (D.T @ D)
        # Constraints as Clarabel cones: A x + s = b, s >= 0 (each two-sided row twice).
        I = sp.identity(N, format="csr")
        D1 = sp.diags([-np.ones(N - n), np.ones(N - n)], [0, n], shape=(N - n, N), format="csr")
        D2 = sp.diags([np.ones(N - 2 * n), -2.0 * np.ones(N - 2 * n), np.ones(N - 2 * n)], [0, n, 2 * n],
                      shape=(max(N - 2 * n, 0), N), format="csr")
        v = np.tile(self.vstep, F + W - 1)
        a = np.tile(self.h, max(F + W - 2, 0))
        eq_rows, eq_b = [], []
        ineq = [(I, box_hi.reshape(-1)), (-I, -box_lo.reshape(-1))]
        if self.settings.velocity:
            ineq += [(D1, v), (-D1, v), (D2, a), (-D2, a)]
        if F <= 1 and F + W > 1 and self.settings.velocity:
            # From rest: zero velocity before the first frame, so its first step obeys the acceleration.
            ineq += [(D1[:n], self.h), (-D1[:n], self.h)]
        if F:
            fixed = sp.hstack([sp.identity(F * n), sp.csr_matrix((F * n, W * n))], format="csr")
            eq_rows.append(fixed)
            eq_b.append(prev.reshape(-1))
        frames, grads = coll_rows
        K = len(frames)
        if K:
            # grad . x_t + s >= lo, s >= 0, with s (the slack) costing SLACK_COST per metre
            data = np.concatenate([-grads.reshape(-1), -np.ones(K)])
            ri = np.concatenate([np.repeat(np.arange(K), n), np.arange(K)])
            cols = ((F + frames) * n)[:, None] + np.arange(n)[None, :]
            ci = np.concatenate([cols.reshape(-1), N + np.arange(K)])
            G = sp.csr_matrix((data, (ri, ci)), shape=(K, N + K))
            ineq = [(sp.hstack([m, sp.csr_matrix((m.shape[0], K))], format="csr"), vec) for m, vec in ineq]
            ineq += [(G, -coll_lo), (sp.hstack([sp.csr_matrix((K, N)), -sp.identity(K)], format="csr"),
                                     np.zeros(K))]
            eq_rows = [sp.hstack([m, sp.csr_matrix((m.shape[0], K))], format="csr") for m in eq_rows]
            P = sp.block_diag([P, sp.csr_matrix((K, K))], format="csr")
            c = np.concatenate([c, np.full(K, SLACK_COST)])
        A = sp.vstack([*eq_rows, *[m for m, _ in ineq]], format="csc")
        b = np.concatenate([*eq_b, *[vec for _, vec in ineq]])
        cones = []
        if eq_rows:
            cones.append(clarabel.ZeroConeT(sum(m.shape[0] for m in eq_rows)))
        cones.append(clarabel.NonnegativeConeT(sum(m.shape[0] for m, _ in ineq)))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_feas = 1e-9
        settings.tol_gap_abs = 1e-9
        settings.tol_gap_rel = 1e-9
        solver = clarabel.DefaultSolver(sp.triu(P, format="csc"), c, A, b, cones, settings)
        sol = solver.solve()
        info.qp_solves += 1
        info.statuses.append(str(sol.status))
        x = np.asarray(sol.x)[:N].reshape(F + W, n)
        return x[F:]

    def _window(self, targets: np.ndarray, q_init: np.ndarray, prev: np.ndarray | None,
                info: OptimiseInfo, first: int = 0) -> np.ndarray:
        """Frames of one window (plus its tail, dropped on return), from the fixed ``prev`` frames;
        ``first``: the clip frame of the window's frame 0 (the balance margins are per clip frame)."""
        W = targets.shape[0]
        tail = np.repeat(q_init[-1:], self.tail, axis=0)
        qbar = np.concatenate([q_init, tail])
        x = None
        st = self.settings
        for it in range(st.max_iterations):
            rows, lo, worst = (np.zeros(0, dtype=np.int64), np.zeros((0, self.n))), np.zeros(0), np.inf
            check = x is not None and it >= st.iterations
            if self.collision is not None and st.collision:
                if check and self._clearance(qbar, info) >= -CLEAR_TOL:
                    break  # the last plan keeps every margin (to CLEAR_TOL): done, no gradients needed
                rows, lo, worst = self._collision_rows(qbar, info)
            elif check:
                break
            info.collision_rows += len(lo)
            if self.balance is not None:  # centre of mass over the feet: rows of the same format
                (bf, bg), blo = self.balance.rows(qbar, first)
                info.balance_rows += len(blo)
                rows = (np.concatenate([rows[0], bf]), np.concatenate([rows[1], bg]))
                lo = np.concatenate([lo, blo])
            H, g = self._linearise(targets, qbar, W)
            box_lo = np.broadcast_to(self.lower, qbar.shape).copy()
            box_hi = np.broadcast_to(self.upper, qbar.shape).copy()
            if it > 0:
                box_lo = np.maximum(box_lo, qbar - TRUST)
                box_hi = np.minimum(box_hi, qbar + TRUST)
            x = self._qp(H, g, prev, box_lo, box_hi, rows, lo, info)
            qbar = x
        return x[:W]

    def run(self, targets: np.ndarray, q_init: np.ndarray, prev: np.ndarray | None = None
            ) -> tuple[np.ndarray, OptimiseInfo]:
        """(T, n_terms, 3, 3) targets and the per-frame IK (T, n_solved) -> the optimised (T, n_solved),
        in overlapping windows; ``prev`` (up to 2 frames) fixes where the trajectory comes from (None:
        from rest at the first frame)."""
        T = targets.shape[0]
        st = self.settings
        info = OptimiseInfo()
        out = np.empty((T, self.n))
        start = 0
        fixed = None if prev is None else np.asarray(prev, dtype=np.float64)[-2:]
        step = max(st.window - st.overlap, 1)
        while start < T:
            stop = min(start + st.window, T)
            x = self._window(targets[start:stop], q_init[start:stop], fixed, info, start)
            keep = stop - start if stop == T else min(step, stop - start)
            out[start:start + keep] = x[:keep]
            start += keep
            fixed = out[max(start - 2, 0):start]
        return out, info
