"""Whole-trajectory retargeting: the per-frame objective over many frames at once, the servo limits and
self-collision as hard constraints (sequential QP, banded in time).

Why: the causal limiter (``limits``) sees one frame at a time, so a fast stroke starts late and arrives
late; with the clip (or a look-ahead) known, the robot can start early and arrive on time. The IK
(offline the clip's, ``clip_ik``; online the per-frame ``solver``) gives the linearisation point; each
SQP iteration minimises, over frames
``t`` of a window,

    sum_t |r_t + J_t (q_t - qbar_t)|^2 + w_posture |q_t - rest|^2 + w_continuity |q_t - q_{t-1}|^2
        + damping |q_t - qbar_t|^2

(``r``, ``J``: the solver's weighted term residuals and Jacobian at ``qbar``, Gauss-Newton) subject to

    lower <= q_t <= upper,  |q_t - q_{t-1}| <= v_max dt,  |q_{t+1} - 2 q_t + q_{t-1}| <= a_max dt^2,
    d_p(qbar_t) + grad d_p(qbar_t) (q_t - qbar_t) >= margin_p   (each geom pair p near contact)

then re-linearises at the result only while the plan still cuts a collision margin (a repair; from the
clip IK a second iteration everywhere bought the OP3 0.01 degrees of mean hand error and Poppy 0.06 for
40 % more time, docs/retarget.md). The clearance rows are also written half-way between frames where a
pair comes closer there than at both frames (validation checks those poses). From the third iteration
on, each repair halves the trust region, and halves it again around the frames that still cut a
margin: box-box distances are only piecewise smooth (edges and faces trade places), and at a fixed
trust region ToddlerBot's repairs stepped past their linearisation and back, leaving the wrists 4 mm
inside each other.
Position, velocity and acceleration rows are exact (linear), so every iterate keeps the limits; each
limit is tightened by ``SLACK`` so the solver's tolerance never crosses one and the causal limiter, run
on the result, changes nothing. Frames after the end of a window (``tail``: as many as it takes to stop
from full speed) hold the last target and carry the same constraints, so the window always ends where
the robot can still stop inside its limits and clear of itself. Windows overlap; each starts from the
two frames the previous one fixed.

QP solver: PIQP (proximal interior point, sparse; pypi ``piqp``), chosen by measurement over Clarabel,
OSQP and proxsuite on these problems (docs/retarget.md): it takes the joint bounds as bounds and the
rate rows two-sided, so its KKT system is half the size of Clarabel's cone form, and it solves the same
windows to the same 1e-9 feasibility 2.7x faster; OSQP's first-order iterations stop at ~1e-4 (too loose
for a hard limit).

Speed (docs/BENCHMARKS.md): the window's linearisation and collision distances are batched over its
frames (``retarget.batched``, ``SelfCollision.near_many``) and the QP's sparsity is built once per
window shape (``_Layout``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from retarget.balance import balance_for
from retarget.batched import WindowResiduals
from retarget.collision import Proximity, SelfCollision

#: Relative tightening of the velocity and acceleration limits (and absolute, rad, of the position
#: limits): far above the QP's 1e-9 tolerance, far below anything a servo notices.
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
#: A half-way pose gets its own collision row where a pair comes closer there than at both frames by
#: this much (m).
DIP = 1e-4
#: Frames either side of a cut margin whose trust region is halved with it.
SPREAD = 3
#: The QP's absolute tolerance (PIQP ``eps_abs``; relative: a tenth of it), far below SLACK.
QP_TOL = 1e-9
#: What plans the windows (the report's ``optimisation.method`` names it).
QP_SOLVER = "piqp"


@dataclass(frozen=True)
class OptimiseSettings:
    """How the whole-trajectory optimisation runs; the defaults are the measured ones (docs/retarget.md)."""

    window: int = 240  # frames per QP
    overlap: int = 40  # frames of a window that the next one solves again
    iterations: int = 1  # SQP iterations (re-linearisations) per window, before any repair
    max_iterations: int = 8  # repairs while a plan still cuts a collision margin by over CLEAR_TOL
    velocity: bool = True  # constraint switches, for the report's "what each constraint cost"
    collision: bool = True
    balance: bool = True  # the robot's retarget.balance, where it has one


@dataclass
class OptimiseInfo:
    """What the optimisation did: QP solves, collision rows, solver status (the plan's clearance is the
    report's measurement of the returned trajectory: ``report.optimisation_record``)."""

    qp_solves: int = 0
    collision_rows: int = 0
    balance_rows: int = 0
    balance: dict | None = None  # the balance replay loop's record (retarget.balance.plan_balanced)
    statuses: list[str] = field(default_factory=list)
    limiter_change_rad: float = 0.0  # what the causal limiter changed afterwards (0: feasible as planned)


class _Layout:
    """The fixed part of a window's QP for ``F`` fixed and ``W`` free frames of ``n`` joints: the cost's
    upper-triangle pattern (per-frame blocks, continuity) and the rate rows as index arrays, so each
    solve only fills in values (``scipy.sparse`` stacking of the blocks cost a fifth of a solve).

    Rate rows (``l <= G x <= u``), with ``velocity``: the first differences (``|.| <= v_max dt``), the
    second (``|.| <= a_max dt^2``) and, from rest, the first frame's step (``|.| <= a_max dt^2``)."""

    def __init__(self, F: int, W: int, n: int, wc: float, vstep: np.ndarray, h: np.ndarray, velocity: bool):
        T = F + W
        self.N = N = T * n
        self.iu0, self.iu1 = np.triu_indices(n)
        base = ((F + np.arange(W)) * n)[:, None]
        rows, cols = [(base + self.iu0).reshape(-1)], [(base + self.iu1).reshape(-1)]
        self.cont_vals = np.zeros(0)
        if wc > 0 and T > 1:
            D = sp.diags([-np.ones(N - n), np.ones(N - n)], [0, n], shape=(N - n, N), format="csr")
            if F:
                D = D[(F - 1) * n:]  # continuity only from the last fixed frame on
            C = sp.triu(2.0 * wc * (D.T @ D)).tocoo()
            rows.append(C.row)
            cols.append(C.col)
            self.cont_vals = C.data
        self.p_rows = np.concatenate(rows).astype(np.int64)
        self.p_cols = np.concatenate(cols).astype(np.int64)
        blocks, bound = [], []
        if velocity and T > 1:
            D1 = sp.diags([-np.ones(N - n), np.ones(N - n)], [0, n], shape=(N - n, N))
            blocks.append(D1)
            bound.append(np.tile(vstep, T - 1))
            if T > 2:
                blocks.append(sp.diags([np.ones(N - 2 * n), -2.0 * np.ones(N - 2 * n), np.ones(N - 2 * n)],
                                       [0, n, 2 * n], shape=(N - 2 * n, N)))
                bound.append(np.tile(h, T - 2))
            if F <= 1:
                # From rest: zero velocity before the first frame, so its first step obeys the acceleration.
                blocks.append(sp.csr_matrix(D1)[:n])
                bound.append(h)
        G = sp.vstack(blocks).tocoo() if blocks else sp.coo_matrix((0, N))
        self.g_rows, self.g_cols, self.g_vals = G.row.astype(np.int64), G.col.astype(np.int64), G.data
        self.m = G.shape[0]
        self.rate = np.concatenate(bound) if bound else np.zeros(0)
        # the fixed frames: x = prev (equality rows)
        self.fixed = None
        if F:
            self.fixed = sp.hstack([sp.identity(F * n), sp.csr_matrix((F * n, W * n))], format="csc")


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
        self._residuals = WindowResiduals(self.solver)
        self._layouts: dict[tuple[int, int], _Layout] = {}
        # None unless the robot's retarget section has `balance` (and the settings keep it)
        self.balance = balance_for(prep) if self.settings.balance else None

    # ------------------------------------------------------------------ one window
    def _linearise(self, targets: np.ndarray, qbar: np.ndarray, n_real: int):
        """Per frame: Hessian block and linear term of the Gauss-Newton cost at ``qbar`` (frames beyond
        ``n_real`` are the tail: only damping towards their point); all frames of the window at once."""
        mp, solver = self.prep.mapping, self.solver
        W, n = qbar.shape
        reg = mp.posture_weight + mp.damping
        H = np.empty((W, n, n))
        g = np.empty((W, n))
        q = qbar[:n_real]
        r, J = self._residuals(q, targets[:n_real])
        JT = J.transpose(0, 2, 1)
        H[:n_real] = JT @ J
        H[:n_real].reshape(n_real, -1)[:, ::n + 1] += reg
        g[:n_real] = ((JT @ (r - (J @ q[:, :, None])[..., 0])[:, :, None])[..., 0]
                      - mp.posture_weight * solver.rest - mp.damping * q)
        H[n_real:] = 1e-2 * np.eye(n)
        g[n_real:] = -1e-2 * qbar[n_real:]
        return H, g

    def _collision_rows(self, qbar: np.ndarray, halfway: bool):
        """Linearised clearance rows at ``qbar`` for the pairs near contact:
        ((frame, gradient), lower bound) at the frames, the same at the half-way poses between frames
        (validation checks those too: a box turning over its edge passes closer between two frames than
        at either), each half-way row on frames ``t`` and ``t + 1`` with half the gradient on each; the
        half-way rows only with ``halfway`` (the repairs: where a check found a pair cutting its margin,
        at a frame or half-way; the first iterations go without them, 15 % of the OP3's plan time)."""
        frames, p = self.collision.near_many(qbar, REACH)
        lo = p.margin - p.distance + (p.grad * qbar[frames]).sum(1)
        if not halfway:
            none = (np.zeros(0, dtype=np.int64), np.zeros((0, self.n)))
            return (frames, p.grad), lo, (none, np.zeros(0))
        mid, t, mp = self._halfway(qbar, frames, p, True)
        mlo = mp.margin - mp.distance + (mp.grad * mid).sum(1)
        return (frames, p.grad), lo, ((t, mp.grad), mlo)

    def _halfway(self, qbar: np.ndarray, frames: np.ndarray, p, with_grad: bool, reach: float = REACH):
        """The pairs near contact half-way between frames ``t`` and ``t + 1`` that come closer there than
        at either frame (where the distance along the step is not convex: a box turning over an edge;
        elsewhere the two frames' rows hold it, and a row that repeats them slows the QP down), looked
        for where either frame has a pair within reach (a frame's step is a few mm to a few cm, REACH
        3 cm); ``reach``: how far outside its margin a half-way pair is still returned. Returns, per
        row: the half-way pose, its ``t``, and the proximity."""
        dist = np.full((len(qbar), self.collision.n_pairs), np.inf)
        dist[frames, p.pair] = p.distance
        near = np.zeros(len(qbar), dtype=bool)
        near[frames] = True
        sel = np.nonzero(near[:-1] | near[1:])[0]
        mid = 0.5 * (qbar[sel] + qbar[sel + 1])
        mf, mp = self.collision.near_many(mid, reach, with_grad)
        t = sel[mf]
        dip = mp.distance < np.minimum(dist[t, mp.pair], dist[t + 1, mp.pair]) - DIP
        mf = mf[dip]
        mp = Proximity(mp.pair[dip], mp.distance[dip], mp.margin[dip], mp.grad[dip])
        return mid[mf], t[dip], mp

    def _clearance(self, qbar: np.ndarray) -> float:
        """The worst (distance - margin) over the frames of ``qbar`` and half-way between them for the
        pairs within reach, without gradients (the check whether another iteration is needed). Half-way
        only the pairs inside their margin count (the check asks whether one is cut by over CLEAR_TOL;
        the rest would only matter where every pair keeps its margin, and then the frames' worst is
        returned instead of a half-way one's): a third of the distances."""
        frames, p = self.collision.near_many(qbar, REACH, with_grad=False)
        prox = (p, self._halfway(qbar, frames, p, False, 0.0)[2])
        return min((float((x.distance - x.margin).min()) for x in prox if len(x.pair)), default=np.inf)

    def _shrink(self, radius: np.ndarray, rows, lo: np.ndarray, mid, qbar: np.ndarray) -> np.ndarray:
        """Halve the trust region around the frames where the last step cut a margin by over CLEAR_TOL
        (its rows held, so the distances' linearisation did not: box edges and faces trade places)."""
        (frames, grads), (mf, mg), mlo = rows, mid[0], mid[1]
        clear = (grads * qbar[frames]).sum(1) - lo  # (distance - margin) at qbar, per row
        mclear = (mg * 0.5 * (qbar[mf] + qbar[mf + 1])).sum(1) - mlo
        bad = np.unique(np.concatenate([frames[clear < -CLEAR_TOL], mf[mclear < -CLEAR_TOL]]))
        if len(bad):
            hit = np.zeros(len(radius), dtype=bool)
            for k in range(-SPREAD, SPREAD + 2):
                hit[np.clip(bad + k, 0, len(radius) - 1)] = True
            radius = np.where(hit, 0.5 * radius, radius)
        return radius

    def _layout(self, F: int, W: int) -> _Layout:
        """The sparsity of a window's QP with ``F`` fixed and ``W`` free frames (built once per shape)."""
        key = (F, W)
        if key not in self._layouts:
            self._layouts[key] = _Layout(F, W, self.n, self.prep.mapping.continuity_weight, self.vstep,
                                         self.h, self.settings.velocity)
        return self._layouts[key]

    def _qp(self, H, g, prev: np.ndarray | None, box_lo: np.ndarray, box_hi: np.ndarray, coll_rows, coll_lo,
            info: OptimiseInfo, mid=None) -> np.ndarray:
        """Solve one window's QP (PIQP, sparse). Variables: the fixed frames ``prev`` (equality rows),
        the W free ones with bounds ``box_lo``/``box_hi`` (W, n), then one slack per clearance row;
        ``coll_rows`` = (frame (K,), gradient (K, n)) of the clearance rows, ``coll_lo`` (K,) their lower
        bounds: ``grad . x_t + s >= lo``, ``s >= 0`` costing SLACK_COST per metre; ``mid`` = ((frame (M,),
        gradient (M, n)), lower bound (M,)) the same half-way between frames ``t`` and ``t + 1``:
        ``grad . (x_t + x_{t+1}) / 2 + s >= lo``."""
        import piqp

        W, n = g.shape
        F = 0 if prev is None else len(prev)
        lay = self._layout(F, W)
        frames, grads = coll_rows
        if mid is not None and len(mid[1]):
            (mf, mg), mlo = mid
            K1, M = len(frames), len(mf)
            entry_row = np.concatenate([np.arange(K1), K1 + np.arange(M), K1 + np.arange(M)])
            frames = np.concatenate([frames, mf, mf + 1])
            grads = np.concatenate([grads, 0.5 * mg, 0.5 * mg])
            coll_lo = np.concatenate([coll_lo, mlo])
        else:
            entry_row = np.arange(len(frames))
        N, K = lay.N, len(coll_lo)
        # Cost: 1/2 x^T P x + c^T x (upper triangle), the fixed frames carrying none; slacks linear.
        p_vals = np.concatenate([2.0 * H[:, lay.iu0, lay.iu1].reshape(-1), lay.cont_vals])
        P = sp.csc_matrix((p_vals, (lay.p_rows, lay.p_cols)), shape=(N + K, N + K))
        c = np.concatenate([np.zeros(F * n), 2.0 * g.reshape(-1), np.full(K, SLACK_COST)])
        if F:
            box_lo = np.concatenate([prev - 1.0, box_lo])
            box_hi = np.concatenate([prev + 1.0, box_hi])
        x_lo = np.concatenate([box_lo.reshape(-1), np.zeros(K)])
        x_hi = np.concatenate([box_hi.reshape(-1), np.full(K, np.inf)])
        rows, cols, vals = [lay.g_rows], [lay.g_cols], [lay.g_vals]
        if K:
            r = lay.m + np.arange(K)
            rows += [np.repeat(lay.m + entry_row, n), r]
            cols += [(((F + frames) * n)[:, None] + np.arange(n)).reshape(-1), N + np.arange(K)]
            vals += [grads.reshape(-1), np.ones(K)]
        m = lay.m + K
        G = h_lo = h_hi = None
        if m:
            G = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(m, N + K))
            h_lo = np.concatenate([-lay.rate, coll_lo])
            h_hi = np.concatenate([lay.rate, np.full(K, np.inf)])
        A = b = None
        if F:
            A = lay.fixed if not K else sp.hstack([lay.fixed, sp.csc_matrix((F * n, K))], format="csc")
            b = prev.reshape(-1)
        solver = piqp.SparseSolver()
        solver.settings.eps_abs = QP_TOL
        solver.settings.eps_rel = 0.1 * QP_TOL
        solver.setup(P, c, A, b, G, h_lo, h_hi, x_lo, x_hi)
        status = solver.solve()
        info.qp_solves += 1
        info.statuses.append("Solved" if status == piqp.PIQP_SOLVED else status.name.removeprefix("PIQP_"))
        return np.asarray(solver.result.x)[F * n:N].reshape(W, n)

    def _window(self, targets: np.ndarray, q_init: np.ndarray, prev: np.ndarray | None,
                info: OptimiseInfo, first: int = 0) -> np.ndarray:
        """Frames of one window (plus its tail, dropped on return), from the fixed ``prev`` frames;
        ``first``: the clip frame of the window's frame 0 (the balance margins are per clip frame)."""
        W = targets.shape[0]
        tail = np.repeat(q_init[-1:], self.tail, axis=0)
        qbar = np.concatenate([q_init, tail])
        x = None
        st = self.settings
        radius = np.full(len(qbar), TRUST)  # per frame: the trust region after the first iteration
        for it in range(st.max_iterations):
            none = (np.zeros(0, dtype=np.int64), np.zeros((0, self.n)))
            rows, lo, mid = none, np.zeros(0), (none, np.zeros(0))
            check = x is not None and it >= st.iterations
            if self.collision is not None and st.collision:
                if check and self._clearance(qbar) >= -CLEAR_TOL:
                    break  # the last plan keeps every margin (to CLEAR_TOL): done, no gradients needed
                rows, lo, mid = self._collision_rows(qbar, check)
                if check and it > 1:  # a later repair: the step halves, and again where the last cut a margin
                    radius = self._shrink(0.5 * radius, rows, lo, mid, qbar)
            elif check:
                break
            info.collision_rows += len(lo) + len(mid[1])
            if self.balance is not None:  # centre of mass over the feet: rows of the same format
                (bf, bg), blo = self.balance.rows(qbar, first)
                info.balance_rows += len(blo)
                rows = (np.concatenate([rows[0], bf]), np.concatenate([rows[1], bg]))
                lo = np.concatenate([lo, blo])
            H, g = self._linearise(targets, qbar, W)
            box_lo = np.broadcast_to(self.lower, qbar.shape).copy()
            box_hi = np.broadcast_to(self.upper, qbar.shape).copy()
            if it > 0:
                box_lo = np.maximum(box_lo, qbar - radius[:, None])
                box_hi = np.minimum(box_hi, qbar + radius[:, None])
            x = self._qp(H, g, prev, box_lo, box_hi, rows, lo, info, mid)
            qbar = x
        return x[:W]

    def run(self, targets: np.ndarray, q_init: np.ndarray, prev: np.ndarray | None = None,
            reuse: tuple[np.ndarray, int, OptimiseInfo] | None = None) -> tuple[np.ndarray, OptimiseInfo]:
        """(T, n_terms, 3, 3) targets and the per-frame IK (T, n_solved) -> the optimised (T, n_solved),
        in overlapping windows; ``prev`` (up to 2 frames) fixes where the trajectory comes from (None:
        from rest at the first frame). ``reuse``: (an earlier plan of the same inputs, the first clip frame
        whose balance margin has changed since, its record): windows that end, tail included, before that
        frame are taken from it as they are, unsolved (the same result: nothing they see has changed), and
        the record is added to (the balance replay's replans, ``retarget.balance.plan_balanced``)."""
        T = targets.shape[0]
        st = self.settings
        info = OptimiseInfo() if reuse is None else reuse[2]
        out = np.empty((T, self.n))
        start = 0
        fixed = None if prev is None else np.asarray(prev, dtype=np.float64)[-2:]
        step = max(st.window - st.overlap, 1)
        while start < T:
            stop = min(start + st.window, T)
            if reuse is not None and start + st.window + self.tail <= reuse[1]:
                x = reuse[0][start:stop]
            else:
                x = self._window(targets[start:stop], q_init[start:stop], fixed, info, start)
            keep = stop - start if stop == T else min(step, stop - start)
            out[start:start + keep] = x[:keep]
            start += keep
            fixed = out[max(start - 2, 0):start]
        return out, info
