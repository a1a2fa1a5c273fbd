"""The per-frame IK objective over a whole clip at once: the linearisation point of the offline plan.

Why: the plan (``retarget.optimise``) linearises its terms around an IK path. Solving that path one
frame at a time (``Solver.solve``: two warm-started LM steps and the clearance penalty's distance
checks per frame) is Python and small numpy operations, ~0.5 ms a frame: as long as the plan's QPs.
Here one warm-started LM step per frame without the penalty picks each frame's branch the way the
causal path does (solved from the rest pose instead, twh_sample1's frames land on other branches, up to
2-3 rad away from the warm-started path on a third of the sampled frames), then Gauss-Newton steps over
every frame at once converge it (``WindowResiduals``: MuJoCo per frame, the rest one numpy expression;
the penalty's distances from ``SelfCollision.near_many``). The continuity term couples neighbouring
frames, so a step is one banded (block-tridiagonal) solve for the whole clip (LAPACK via
``scipy.linalg.solveh_banded``); joints at a bound whose step points outward are held there, as in
``Solver.solve``.

Objective (the per-frame solver's, summed over the clip, continuity to both neighbours)::

    sum_t |r_t(q_t)|^2 + w_posture |q_t - rest|^2 + w_continuity |q_t - q_(t-1)|^2
        + w_collision sum_pairs max(0, margin_p - d_p(q_t))^2,    lower <= q_t <= upper

the clearance penalty only in the last steps (from a start that ignores it, the penalty's first
linearisation is from deep inside a margin; two plain steps first bring the path to the terms' optimum).
The report's "before limits" is this path: the IK before the velocity and acceleration limits and
before collision becomes a hard constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, solveh_banded

from retarget.batched import WindowResiduals
from retarget.solver import BACKTRACKS, held_at_bounds

#: Gauss-Newton steps over the clip after the per-frame start, the last CONTACT_STEPS of them with the
#: per-frame IK's clearance penalty (three steps, or one with the penalty, and ToddlerBot's twh_sample1
#: plan fails validation: docs/retarget.md).
STEPS = 4
CONTACT_STEPS = 2
#: Stop early once no joint of any frame moves by more than this (rad): ``Solver.solve``'s tolerance.
TOL = 1e-5


def _banded(H: np.ndarray, wc: float) -> np.ndarray:
    """Upper banded storage (``solveh_banded``, bandwidth n) of the clip's Hessian: the per-frame
    blocks ``H`` (T, n, n) on the diagonal, ``-wc I`` between neighbouring frames."""
    T, n, _ = H.shape
    ab = np.zeros((n + 1, T * n))
    for k in range(n):  # element (t n + b - k, t n + b) of superdiagonal k, inside block t
        ab[n - k].reshape(T, n)[:, k:] = H[:, np.arange(n - k), np.arange(k, n)]
    ab[0, n:] = -wc
    return ab


def _solve(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return solveh_banded(ab, rhs, check_finite=False)
    except LinAlgError:  # no posture weight, no damping and a joint no term sees: regularise slightly
        ab = ab.copy()
        ab[-1] += 1e-9 * (1.0 + float(np.abs(ab[-1]).max()))
        return solveh_banded(ab, rhs, check_finite=False)


def _bounded_step(H: np.ndarray, g: np.ndarray, wc: float, Q: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray) -> np.ndarray:
    """(T, n) the Newton step ``-A^-1 g`` of the clip (``A``: blocks ``H`` (T, n, n), ``-wc I`` between
    neighbouring frames), with the joints ``solver.held_at_bounds`` holds at a bound (their rows and
    columns made identity rows in the banded system, as ``Solver.solve`` drops them from its dense one);
    ``H`` and ``g`` are changed."""
    T, n = g.shape
    step = _solve(_banded(H, wc), -g.reshape(-1)).reshape(T, n)
    blocked = held_at_bounds(Q, step, lo, hi)
    if blocked is None:
        return step
    t, a = np.nonzero(blocked)
    H[t, a, :] = 0.0
    H[t, :, a] = 0.0
    H[t, a, a] = 1.0
    g[t, a] = 0.0
    ab = _banded(H, wc)
    flat = t * n + a
    ab[0, flat[flat >= n]] = 0.0  # no coupling to the same joint one frame before
    after = flat + n
    ab[0, after[after < T * n]] = 0.0  # nor one frame after
    return _solve(ab, -g.reshape(-1)).reshape(T, n)


@dataclass
class _Evaluation:
    """The clip objective's pieces at a path: per frame the residuals ``r`` (T, m), Jacobians ``J``
    (T, m, n) and squared residuals ``terms`` (T,, the penalty included); with ``contacts`` the clearance
    penalty's rows (frame, residual, Jacobian row)."""

    r: np.ndarray
    J: np.ndarray | None  # None: evaluated without Jacobians
    terms: np.ndarray
    contacts: bool
    frames: np.ndarray
    rc: np.ndarray
    Jc: np.ndarray

    def replaced(self, idx: np.ndarray, sub: _Evaluation, take: np.ndarray) -> _Evaluation:
        """This evaluation with frames ``idx[take]`` taken from ``sub`` (an evaluation of frames ``idx``)."""
        frames = idx[take]
        r, terms = self.r.copy(), self.terms.copy()
        r[frames], terms[frames] = sub.r[take], sub.terms[take]
        J = None
        if sub.J is not None:
            J = self.J.copy()
            J[frames] = sub.J[take]
        old = ~np.isin(self.frames, frames)  # the penalty rows of the frames kept
        new = take[sub.frames]  # and those of the frames taken
        rows = np.concatenate([self.frames[old], idx[sub.frames[new]]])
        return _Evaluation(r, J, terms, self.contacts, rows, np.concatenate([self.rc[old], sub.rc[new]]),
                           np.concatenate([self.Jc[old], sub.Jc[new]]))


class ClipIK:
    """The IK path of a clip for one prepared robot + skeleton (``pipeline.Prepared``)."""

    def __init__(self, prep, steps: int = STEPS):
        self.prep = prep
        self.steps = steps
        self._residuals = WindowResiduals(prep.solver)

    def start(self, targets: np.ndarray, first_iterations: int, first_tol: float) -> np.ndarray:
        """(T, n) one LM step per frame from the previous frame, without the clearance penalty; the first
        frame from rest, converged (``first_iterations``, ``first_tol``: the causal path's first frame)."""
        solver = self.prep.solver
        out = np.empty((targets.shape[0], solver.kin.n))
        q = solver.solve(targets[0], solver.rest, iterations=first_iterations, tol=first_tol,
                         continuity=False, contacts=False)
        out[0] = q
        for t in range(1, targets.shape[0]):
            q = solver.solve(targets[t], q, iterations=1, contacts=False)
            out[t] = q
        return out

    def refine(self, targets: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Gauss-Newton steps of the clip objective from ``Q`` (T, n), the last ``CONTACT_STEPS`` with the
        clearance penalty (the per-frame IK's: the pairs inside their margin, ``Solver.set_collision``);
        returns the path. A step that moves no joint by ``TOL`` ends the steps without the penalty (on
        to the first with it) or all of them."""
        solver, mp = self.prep.solver, self.prep.mapping
        T, n = Q.shape
        wp, wc = mp.posture_weight, mp.continuity_weight
        lo, hi = solver.lower, solver.upper
        Q = np.clip(Q, lo, hi)
        ends = np.full(T, 2.0 * wc)
        ends[[0, -1]] = wc if T > 1 else 0.0
        diag = np.arange(n)
        first_contact = self.steps - CONTACT_STEPS if solver.contacts is not None else self.steps
        ev = None
        it = 0
        while it < self.steps:
            contacts = it >= first_contact
            if ev is None or ev.contacts != contacts:
                ev = self._evaluate(Q, targets, contacts)
            JT = ev.J.transpose(0, 2, 1)
            H = JT @ ev.J
            H[:, diag, diag] += wp + mp.damping + ends[:, None]
            g = (JT @ ev.r[..., None])[..., 0] + wp * (Q - solver.rest)
            if len(ev.frames):
                np.add.at(H, ev.frames, ev.Jc[:, :, None] * ev.Jc[:, None, :])
                np.add.at(g, ev.frames, ev.Jc * ev.rc[:, None])
            d = wc * np.diff(Q, axis=0)  # continuity's gradient: wc (2 q_t - q_(t-1) - q_(t+1))
            g[1:] += d
            g[:-1] -= d
            last = it == self.steps - 1  # the evaluations at its poses need no Jacobians
            step, ev = self._line_search(targets, Q, _bounded_step(H, g, wc, Q, lo, hi), ev, not last)
            Q = np.clip(Q + step, lo, hi)
            converged = float(np.abs(step).max()) < TOL
            if converged and it >= first_contact:
                break
            it = max(it + 1, first_contact) if converged else it + 1
        return Q

    def _evaluate(self, X: np.ndarray, targets: np.ndarray, contacts: bool,
                  with_jac: bool = True) -> _Evaluation:
        """Residuals, Jacobians (with ``with_jac``) and (with ``contacts``) the clearance penalty's rows
        at poses ``X``."""
        r, J = self._residuals(X, targets, with_jac)
        terms = (r * r).sum(1)
        if not contacts:
            return _Evaluation(r, J, terms, False, np.zeros(0, dtype=np.int64), np.zeros(0),
                               np.zeros((0, X.shape[1])))
        c = self.prep.solver.contacts
        frames, p = c.collision.near_many(X, 0.0, with_jac)  # the pairs inside their margin, per frame
        rc, Jc = c.rows(p)
        np.add.at(terms, frames, rc * rc)
        return _Evaluation(r, J, terms, True, frames, rc, Jc)

    def _frame_costs(self, X: np.ndarray, terms: np.ndarray, ref: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(k,) the share of the clip objective of frames ``idx`` at poses ``X`` (k, n): ``terms`` (k,)
        their squared term residuals (and clearance penalty), posture, and continuity to their
        neighbours in ``ref`` (T, n), which stay where they are."""
        mp, rest = self.prep.mapping, self.prep.solver.rest
        f = terms + mp.posture_weight * ((X - rest) ** 2).sum(1)
        before, after = idx > 0, idx < len(ref) - 1
        f[before] += mp.continuity_weight * ((X[before] - ref[idx[before] - 1]) ** 2).sum(1)
        f[after] += mp.continuity_weight * ((ref[idx[after] + 1] - X[after]) ** 2).sum(1)
        return f

    def _line_search(self, targets: np.ndarray, Q: np.ndarray, step: np.ndarray, ev: _Evaluation,
                     with_jac: bool = True) -> tuple[np.ndarray, _Evaluation]:
        """``step``, halved (``BACKTRACKS`` times at most, then dropped) on the frames whose share of the
        objective it does not lower, their neighbours held (a fast or jumping motion starts far from the
        optimum, where a full Gauss-Newton step can overshoot; ``Solver.solve`` backtracks likewise),
        and the evaluation at the poses it leads to (the next step's: each frame is evaluated once per
        halving it needs, not again; without Jacobians unless ``with_jac``). ``ev``: the evaluation at
        ``Q``."""
        solver = self.prep.solver
        idx = np.arange(len(Q))
        f0 = self._frame_costs(Q, ev.terms, Q, idx)
        step = step.copy()
        for _ in range(BACKTRACKS + 1):
            X = np.clip(Q[idx] + step[idx], solver.lower, solver.upper)
            sub = self._evaluate(X, targets[idx], ev.contacts, with_jac)
            worse = self._frame_costs(X, sub.terms, Q, idx) > f0[idx]
            ev = ev.replaced(idx, sub, ~worse)
            idx = idx[worse]
            if not len(idx):
                break
            step[idx] *= 0.5
        step[idx] = 0.0  # no descent along this step: the frame stays (and keeps its evaluation)
        return step, ev

    def __call__(self, targets: np.ndarray, first_iterations: int, first_tol: float) -> np.ndarray:
        """(T, n_terms, 3, 3) targets -> the clip's IK path (T, n_solved)."""
        return self.refine(targets, self.start(targets, first_iterations, first_tol))
