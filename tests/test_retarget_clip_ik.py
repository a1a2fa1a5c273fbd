"""The offline plan's IK over the whole clip (retarget/clip_ik.py): each Gauss-Newton step is the exact
Newton step of the clip's objective with the per-frame solver's active set on the bounds, the steps
lower the objective from their start, and on a real clip the result beats the per-frame IK's."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path
from retarget_helpers import random_motion

from embody.motion import read_bvh
from embody.robot import load_robot
from retarget.batched import WindowResiduals
from retarget.clip_ik import ClipIK, _bounded_step
from retarget.pipeline import FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL, FrameStepper, motion_targets, prepare


def _dense_step(H, g, wc, Q, lo, hi):
    """The same step from the dense (T n x T n) system: Newton step, then the joints at a bound whose
    step points outward held and the rest re-solved."""
    T, n = g.shape
    A = np.zeros((T * n, T * n))
    for t in range(T):
        A[t * n:(t + 1) * n, t * n:(t + 1) * n] = H[t]
        if t + 1 < T:
            A[t * n + np.arange(n), (t + 1) * n + np.arange(n)] = -wc
            A[(t + 1) * n + np.arange(n), t * n + np.arange(n)] = -wc
    step = -np.linalg.solve(A, g.reshape(-1))
    q = Q.reshape(-1)
    blocked = ((q <= np.tile(lo, T) + 1e-12) & (step < 0)) | ((q >= np.tile(hi, T) - 1e-12) & (step > 0))
    if blocked.any():
        free = ~blocked
        step = np.zeros(T * n)
        step[free] = -np.linalg.solve(A[free][:, free], g.reshape(-1)[free])
    return step.reshape(T, n)


@pytest.mark.parametrize("seed", range(4))
def test_a_clip_step_is_the_dense_newton_step_with_the_bounds_held(seed):
    rng = np.random.default_rng(seed)
    T, n, wc = 9, 4, 0.3
    M = rng.normal(size=(T, 6, n))
    H = M.transpose(0, 2, 1) @ M + 0.1 * np.eye(n) + 2 * wc * np.eye(n)
    g = rng.normal(size=(T, n))
    lo, hi = -np.ones(n), np.ones(n)
    Q = rng.uniform(lo, hi, (T, n))
    Q[rng.random((T, n)) < 0.3] = -1.0  # joints at their bounds, some of them pushed outward
    Q[rng.random((T, n)) < 0.2] = 1.0
    want = _dense_step(H, g, wc, Q, lo, hi)
    got = _bounded_step(H.copy(), g.copy(), wc, Q, lo, hi)
    np.testing.assert_allclose(got, want, atol=1e-10)
    assert (np.abs(want) > 1e-6).sum() > T  # a real step, not zeros


def _clip_objective(prep, targets, Q) -> float:
    """The clip's objective (clip_ik's docstring): terms, posture, continuity, clearance penalty."""
    solver, mp = prep.solver, prep.mapping
    r, _ = WindowResiduals(solver)(Q, targets, with_jac=False)
    total = float((r * r).sum()) + mp.posture_weight * float(((Q - solver.rest) ** 2).sum())
    total += mp.continuity_weight * float((np.diff(Q, axis=0) ** 2).sum())
    c = solver.contacts
    if c is not None:
        _, p = c.collision.near_many(Q, 0.0, with_grad=False)
        total += c.sqrt_w ** 2 * float(((p.margin - p.distance) ** 2).sum())
    return total


def _clip_and_sequential(spec, motion):
    prep = prepare(spec, motion.skeleton)
    targets = motion_targets(prep, motion)
    clip = ClipIK(prep)(targets, FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL)
    stepper = FrameStepper(prep, spec.rate_hz)
    seq = np.array([stepper.ideal(targets[t]) for t in range(len(targets))])
    return prep, targets, clip, seq


@pytest.mark.parametrize("robot", ["op3", "poppy_torso", "toddlerbot"])
def test_the_clip_steps_lower_the_objective_from_their_start_also_on_jumps(robot):
    """From the per-frame start the Gauss-Newton steps only go down, also where a random walk with jumps
    puts the start far from the optimum (a full step overshoots there: the line search halves it)."""
    spec = load_robot(robot)
    prep = prepare(spec, random_motion(11, 60, 0.6, True).skeleton)
    targets = motion_targets(prep, random_motion(11, 60, 0.6, True))
    ik = ClipIK(prep)
    start = ik.start(targets, FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL)
    clip = ik.refine(targets, start)
    s = prep.solved
    assert (clip >= prep.lower[s]).all() and (clip <= prep.upper[s]).all()
    assert _clip_objective(prep, targets, clip) < _clip_objective(prep, targets, start)


def test_the_line_search_lets_no_frame_go_up():
    """A step far past the optimum (1 rad per joint, random): what the line search keeps of it lowers,
    or keeps, every frame's share of the objective (its neighbours held), and still moves frames."""
    motion = random_motion(5, 40, 0.1, False)
    prep = prepare(load_robot("op3"), motion.skeleton)
    targets = motion_targets(prep, motion)
    ik = ClipIK(prep)
    Q = ik.start(targets, FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL)
    step = np.random.default_rng(0).normal(0.0, 1.0, Q.shape)

    def terms(X):
        r, _ = WindowResiduals(prep.solver)(X, targets, with_jac=False)
        return (r * r).sum(1)

    def costs(X):
        return ik._frame_costs(X, terms(X), Q, np.arange(len(Q)))

    kept, _ = ik._line_search(targets, Q, step, ik._evaluate(Q, targets, contacts=False))
    moved = np.clip(Q + kept, prep.solver.lower, prep.solver.upper)
    assert (costs(moved) <= costs(Q) + 1e-12).all()
    assert (np.abs(kept).max(axis=1) > 0).sum() > 5


def test_the_clip_ik_on_twh_sample1_beats_the_per_frame_ik_and_keeps_its_branch():
    """The OP3 on the fast GENEA clip: a lower objective than the per-frame IK's (measured 1754 vs 1853),
    on the same branch (90 % of the frames within 0.1 rad of it, measured 0.095; solved from the rest pose
    instead, a third of the sampled frames would be 0.8-2.3 rad away). Not a law: on other clips either
    local optimum can be the lower one (docs/retarget.md)."""
    spec = load_robot("op3")
    motion = read_bvh(shared_path("genea2023", "twh_sample1.bvh"))
    prep, targets, clip, seq = _clip_and_sequential(spec, motion)
    assert _clip_objective(prep, targets, clip) < _clip_objective(prep, targets, seq)
    moved = np.abs(clip - seq).max(axis=1)
    assert np.percentile(moved, 90) < 0.15
