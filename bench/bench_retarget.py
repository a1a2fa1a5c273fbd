"""Retargeting speed (frames/s) for the OP3, and the solver choice measured against general solvers.

Also the whole-trajectory optimisation (offline, ``retarget.pipeline.optimise_targets``) and the online
receding horizon (``OnlineRetargeter(lookahead=20)``, chunks of 30 frames) beside the causal limiter,
with the targets >= 1,000 frames/s offline and >= 5x real-time headroom online.

Run from the repository root on one core: ``taskset -c 0 .venv/bin/python -m bench.bench_retarget`` (the
optimisation's figures are process CPU time, so other processes' turns on a shared machine do not count,
but their cache and memory traffic still does: rerun on a quiet machine). Uses the GENEA 2023 sample
``twh_sample1.bvh`` from ``../shared/data`` when present (else a synthetic motion of the same length).
Measured in one process on one core: the per-frame core (human targets -> IK -> limits), the whole
``retarget_motion`` (also FK, resampling checks and the quality report), and, as baselines on the same
frames and targets, ``scipy.optimize.least_squares`` (bounded trust region) and ``mink`` (one QP per
differential-IK step, DAQP), each warm-started from the previous frame.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import embody  # noqa: E402,F401
from bench._report import machine, write_section  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO.parent / "shared" / "data" / "genea2023" / "twh_sample1.bvh"
TARGET_FPS = 3000.0
TARGET_OPT_FPS = 1000.0
TARGET_ONLINE_HEADROOM = 5.0
LOOKAHEAD = 20
CHUNK = 30


def _motion():
    from embody.motion import read_bvh

    if SAMPLE.exists():
        return read_bvh(SAMPLE), SAMPLE.name
    sys.path.insert(0, str(REPO / "tests"))
    from retarget_helpers import random_motion

    return random_motion(0, 759, 0.05, False), "synthetic random motion (759 frames)"


def _median(fn, runs: int = 5, clock=time.perf_counter) -> float:
    fn()
    times = []
    for _ in range(runs):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def _interleaved(fns: dict, runs: int = 7, clock=time.process_time) -> dict:
    """Median process CPU time of each function, timed in turns (A, B, C, A, B, C, ...) after one warm-up
    each: this VM's speed drifts by up to 1.5x over seconds to minutes, so figures timed one after the
    other in separate blocks can differ by that much; in turns, each median sees the same spread of speeds,
    and their ratios hold."""
    for fn in fns.values():
        fn()
    times = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            t0 = clock()
            fn()
            times[k].append(clock() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _scipy_baseline(prep, targets, frames: int) -> float:
    """seconds per frame for scipy's bounded least squares on the same residuals and start points."""
    from scipy.optimize import least_squares

    solver = prep.solver
    mp = prep.mapping
    wp, wc = np.sqrt(mp.posture_weight), np.sqrt(mp.continuity_weight)
    q = solver.solve(targets[0], solver.rest, iterations=300, tol=1e-12, continuity=False)
    t0 = time.perf_counter()
    for t in range(frames):
        prev = q.copy()

        def fun(x, t=t, prev=prev):
            r, _ = solver.residuals(x, targets[t], with_jac=False)
            return np.concatenate([r, wp * (x - solver.rest), wc * (x - prev)])

        def jac(x, t=t):
            _, J = solver.residuals(x, targets[t])
            return np.vstack([J, wp * np.eye(len(x)), wc * np.eye(len(x))])

        q = least_squares(fun, prev, jac=jac, bounds=(solver.lower, solver.upper),
                          method="trf", max_nfev=10).x
    return (time.perf_counter() - t0) / frames


def _mink_baseline(prep, targets, frames: int) -> float | None:
    """seconds per frame for mink: position tasks for wrists and elbows in the body frame, posture,
    configuration limits, 3 differential-IK steps (one DAQP QP each) per frame."""
    try:
        import mink
    except ImportError:
        return None
    import mujoco

    kin = prep.solver.kin
    model = kin.model
    # mink needs real limits in the model: put the retargeting bounds on the solved joints.
    model.jnt_limited[kin.jids] = 1
    model.jnt_range[kin.jids, 0] = prep.solver.lower
    model.jnt_range[kin.jids, 1] = prep.solver.upper
    for i in range(model.njnt):
        if i not in set(kin.jids.tolist()) and model.jnt_type[i] != mujoco.mjtJoint.mjJNT_FREE:
            model.jnt_limited[i] = 0
    cfg = mink.Configuration(model)
    names = prep.mapping.points
    for name in ("l_wrist", "r_wrist", "l_elbow", "r_elbow"):
        if name not in names:
            return None
    # sites for the points (mink frame tasks work on sites/bodies); rebuild via MjSpec would be
    # cleaner, bodies + offsets are approximated by the body frames here (timing only).
    tasks = [mink.FrameTask(names[n].body, "body", position_cost=1.0, orientation_cost=0.0)
             for n in ("l_wrist", "r_wrist", "l_elbow", "r_elbow")]
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target(model.qpos0)
    limits = [mink.ConfigurationLimit(model)]
    cfg.update(model.qpos0)
    rng = np.random.default_rng(0)
    goals = [mink.SE3.from_translation(rng.normal(0.0, 0.05, 3) + cfg.get_transform_frame_to_world(
        t.frame_name, "body").translation()) for t in tasks]
    for t, g in zip(tasks, goals, strict=True):
        t.set_target(g)
    dt = 1.0 / 30.0
    t0 = time.perf_counter()
    for _ in range(frames):
        for _ in range(3):
            vel = mink.solve_ik(cfg, [*tasks, posture], dt, "daqp", damping=1e-4, limits=limits)
            cfg.integrate_inplace(vel, dt)
    return (time.perf_counter() - t0) / frames


def _online(spec, motion, lookahead: int) -> None:
    from retarget import OnlineRetargeter

    online = OnlineRetargeter(spec, motion.skeleton, lookahead=lookahead)
    for start in range(0, motion.n_frames, CHUNK):
        online.push(motion.slice(start, min(start + CHUNK, motion.n_frames)))
    online.flush()


def _ideal(prep, targets) -> None:
    from retarget.clip_ik import ClipIK
    from retarget.pipeline import FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL

    ClipIK(prep)(targets, FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL)


def main() -> None:
    from embody.robot import load_robot
    from retarget import retarget_motion
    from retarget.optimise import QP_SOLVER, OptimiseSettings
    from retarget.pipeline import motion_targets, optimise_targets, prepare, retarget_targets

    load0 = os.getloadavg()[0]
    spec = load_robot("op3")
    motion, label = _motion()
    T = motion.n_frames
    prep = prepare(spec, motion.skeleton)
    targets = motion_targets(prep, motion)

    t_core = _median(lambda: retarget_targets(prep, targets, spec.rate_hz))
    t_targets = _median(lambda: motion_targets(prep, motion))
    t_full = _median(lambda: retarget_motion(motion, spec, source=label), runs=3)
    prep.self_collision()  # built once per robot (what prepare's users share), not per clip
    # the same core without the clearance penalty between the MJCF's collision geoms, for its cost
    plain_core = prepare(spec, motion.skeleton)
    plain_core.solver.contacts = None
    # two SQP iterations per window (the default before the clip IK; OP3 -0.01 deg of hand error, Poppy -0.06)
    two = OptimiseSettings(iterations=2)
    # CPU time of this process (on a shared machine wall time also counts other processes' turns), in turns
    cpu = _interleaved({
        "core": lambda: retarget_targets(prep, targets, spec.rate_hz),
        "plain": lambda: retarget_targets(plain_core, targets, spec.rate_hz),
        "opt": lambda: optimise_targets(prep, targets, spec.rate_hz),
        "opt2": lambda: optimise_targets(prep, targets, spec.rate_hz, None, two),
        # the plan's linearisation point alone (the IK over the clip, retarget.clip_ik)
        "ik": lambda: _ideal(prep, targets),
        "online_causal": lambda: _online(spec, motion, 0),
        "online": lambda: _online(spec, motion, LOOKAHEAD),
    })
    t_core_cpu, t_plain_cpu, t_opt, t_opt2 = cpu["core"], cpu["plain"], cpu["opt"], cpu["opt2"]
    t_ik, t_online_causal, t_online = cpu["ik"], cpu["online_causal"], cpu["online"]
    duration = T / float(spec.rate_hz)
    core_fps = T / t_core
    frames_with_targets = T / (t_core + t_targets)
    # one LM iteration (residuals + Jacobian + bounded step) at a typical frame
    q = prep.solver.solve(targets[T // 2], prep.solver.rest, iterations=50)
    n_it = 2000
    t0 = time.perf_counter()
    for _ in range(n_it):
        prep.solver.solve(targets[T // 2], q, iterations=1, tol=0.0)
    t_iter = (time.perf_counter() - t0) / n_it

    n_base = min(200, T)
    # scipy needs a fixed number of residuals: compare on the matching terms only (no clearance rows)
    plain = prepare(spec, motion.skeleton)
    plain.solver.contacts = None
    t_scipy = _scipy_baseline(plain, targets, n_base)
    t_mink = _mink_baseline(prepare(spec, motion.skeleton), targets, n_base)

    per_frame_us = 1e6 * t_core / T
    rows = [
        f"| core: targets -> IK (warm-started, {prep.mapping.iterations} LM steps max) -> limits | "
        f"{core_fps:,.0f} | {per_frame_us:.0f} us |",
        f"| same, process CPU time instead of wall time | {T / t_core_cpu:,.0f} | "
        f"{1e6 * t_core_cpu / T:.0f} us |",
        f"| same without the self-collision penalties, CPU time | {T / t_plain_cpu:,.0f} | "
        f"{1e6 * t_plain_cpu / T:.0f} us |",
        f"| core + human FK and targets | {frames_with_targets:,.0f} | "
        f"{1e6 * (t_core + t_targets) / T:.0f} us |",
        f"| `retarget_motion` end to end (incl. quality report) | {T / t_full:,.0f} | "
        f"{1e6 * t_full / T:.0f} us |",
        f"| one LM step (residuals + MuJoCo Jacobians + bounded solve) | {1 / t_iter:,.0f} steps/s | "
        f"{1e6 * t_iter:.0f} us |",
        f"| baseline: scipy `least_squares` (trf, bounds), same residuals | {1 / t_scipy:,.0f} | "
        f"{1e6 * t_scipy:.0f} us ({t_scipy / (t_core / T):.1f}x the core's wall time per frame) |",
    ]
    rows += [
        f"| **offline whole-trajectory optimisation** (IK + SQP, {QP_SOLVER}), CPU time | {T / t_opt:,.0f} | "
        f"{1e6 * t_opt / T:.0f} us ({t_opt / t_core_cpu:.2f}x the causal core's time) |",
        f"| same with two SQP iterations per window (`OptimiseSettings(iterations=2)`), CPU time | "
        f"{T / t_opt2:,.0f} | {1e6 * t_opt2 / T:.0f} us "
        f"({t_opt2 / t_core_cpu:.2f}x the causal core's time) |",
        f"| of which the clip's IK (the plan's linearisation point, `retarget.clip_ik`), CPU time | "
        f"{T / t_ik:,.0f} | "
        f"{1e6 * t_ik / T:.0f} us ({100 * t_ik / t_opt:.0f} % of the plan) |",
        f"| online, causal limiter (no look-ahead), chunks of {CHUNK}, CPU time | "
        f"{T / t_online_causal:,.0f} | {1e6 * t_online_causal / T:.0f} us "
        f"({duration / t_online_causal:.0f}x real time) |",
        f"| **online, receding horizon, {LOOKAHEAD}-frame look-ahead** "
        f"(+{1000 * LOOKAHEAD / spec.rate_hz:.0f} ms latency), chunks of {CHUNK}, CPU time | "
        f"{T / t_online:,.0f} | {1e6 * t_online / T:.0f} us ({duration / t_online:.1f}x real time) |",
    ]
    if t_mink is not None:
        rows.append(f"| baseline: mink (4 frame tasks + posture, 3 DAQP QP steps per frame) | "
                    f"{1 / t_mink:,.0f} | {1e6 * t_mink:.0f} us "
                    f"({t_mink / (t_core / T):.1f}x the core's wall time per frame) |")
    else:
        rows.append("| baseline: mink | not installed | - |")
    verdict = "meets" if core_fps >= TARGET_FPS else "DOES NOT meet"
    body = "\n".join([
        "## Retargeting (OP3)",
        "",
        f"Machine: {machine()}; load average {load0:.1f} before and {os.getloadavg()[0]:.1f} after the "
        f"run. Command: `taskset -c 0 .venv/bin/python -m bench.bench_retarget` (one process, one thread, "
        f"{len(os.sched_getaffinity(0))} CPU allowed). Motion: {label}, {T} frames at {motion.fps:g} fps; "
        f"robot `op3`, {len(prep.solved)} solved joints, {len(prep.mapping.terms)} terms. Medians of 5 "
        f"runs (3 for `retarget_motion`); the CPU-time rows: medians of 7, timed in turns (this VM's speed "
        f"drifts over seconds to minutes).",
        "",
        "| what | frames/s | per frame |",
        "|---|---:|---:|",
        *rows,
        "",
        f"Target: >= {TARGET_FPS:,.0f} frames/s for the core on one core (100x real time at 30 fps): "
        f"{verdict} it ({core_fps:,.0f} wall, {T / t_core_cpu:,.0f} CPU). Baselines run on the first "
        f"{n_base} frames; mink's objective (frame positions) differs from ours, so it times the solver "
        f"machinery, not the result.",
        "",
        f"Targets for the optimisation: offline >= {TARGET_OPT_FPS:,.0f} frames/s on one core: "
        f"{'meets' if T / t_opt >= TARGET_OPT_FPS else 'DOES NOT meet'} it ({T / t_opt:,.0f}; with two SQP "
        f"iterations {T / t_opt2:,.0f}; the causal core {T / t_core_cpu:,.0f}, the IK pass alone "
        f"{T / t_ik:,.0f}); online >= "
        f"{TARGET_ONLINE_HEADROOM:g}x real time: "
        f"{'meets' if duration / t_online >= TARGET_ONLINE_HEADROOM else 'DOES NOT meet'} "
        f"it ({duration / t_online:.1f}x; the causal limiter online {duration / t_online_causal:.0f}x).",
    ])
    print(body)
    write_section("retarget", body)


if __name__ == "__main__":
    main()
