"""Benchmark: validating 60 s of 30 fps OP3 motion, and rendering 640x360 frames, on one CPU core.

Targets (issue 3): validation <= 1.5 s without rendering (>= 40x real time); rendering >= 15 frames/s.
The baseline, measured in the same process, is the same validation at Menagerie's own solver settings
(2 ms timestep, 100 solver iterations), which shows what the 4 ms model timestep buys.

Run: ``.venv/bin/python -m bench.bench_validate`` from the repository root.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

import embody  # noqa: F401  (MUJOCO_GL before mujoco)
from bench._report import machine, median_time, write_section
from embody.robot import load_robot
from embody.trajectory import Trajectory
from sim import render
from sim.model import build
from sim.validate import validate

SECONDS = 60.0
FPS = 30.0
RENDER_FRAMES = 150
BVH = Path(__file__).resolve().parents[2] / "shared" / "data" / "genea2023" / "welcome.bvh"


def gesture(spec, seconds: float) -> np.ndarray:
    """In-limit arm and head motion with several frequencies, legs at the standing pose."""
    t = np.arange(int(seconds * FPS)) / FPS
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (len(t), 1))
    rng = np.random.default_rng(0)
    for name, amp in (("l_sho_pitch", 30), ("r_sho_pitch", 30), ("l_sho_roll", 10), ("r_sho_roll", 10),
                      ("l_el", 10), ("r_el", 10), ("head_pan", 20), ("head_tilt", 8)):
        f = rng.uniform(0.2, 0.9, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        wave = sum(np.sin(2 * np.pi * fi * t + p) for fi, p in zip(f, ph, strict=True)) / 3
        sign = 1 if name.startswith("r_") or name.startswith("head") else -1
        offset = {"l_el": -15, "r_el": 15, "l_sho_roll": -20, "r_sho_roll": 20}.get(name, 0)
        q[:, spec.index(name)] += np.radians(offset + amp * wave * (sign if "roll" in name else 1))
    return q


def median_cpu(fn, runs: int) -> float:
    """Median CPU time of this process (robust to other load on a shared machine; one thread)."""
    times = []
    for _ in range(runs):
        c0 = time.process_time()
        fn()
        times.append(time.process_time() - c0)
    return float(np.median(times))


def main() -> None:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        core = "pinned to one core"
    except (AttributeError, OSError):
        core = "not pinned"
    spec = load_robot("op3")
    t_load = median_time(lambda: load_robot("op3"), runs=5)
    t_build = median_time(lambda: build(spec), runs=5)
    traj = Trajectory(spec.joint_names, gesture(spec, SECONDS), FPS)

    sim = build(spec)
    report = validate(spec, traj, sim=sim)
    t_validate = median_time(lambda: validate(spec, traj, sim=sim), runs=5)
    cpu_validate = median_cpu(lambda: validate(spec, traj, sim=sim), runs=3)

    base = build(spec, timestep=0.002)
    base.model.opt.iterations = 100
    base.model.opt.ls_iterations = 50
    base_report = validate(spec, traj, sim=base)
    t_base = median_time(lambda: validate(spec, traj, sim=base), runs=3)

    replay = report.replay
    short = dataclasses.replace(replay, commanded=replay.commanded[:RENDER_FRAMES],
                                achieved=replay.achieved[:RENDER_FRAMES], qpos=replay.qpos[:RENDER_FRAMES])

    def render_all(avatar=None):
        for _ in render.frames(short, 640, 360, avatar):
            pass

    t_render = median_time(render_all, runs=3)
    render_fps = RENDER_FRAMES / t_render
    avatar_line = ""
    if BVH.is_file():
        avatar = render.load_avatar(BVH, FPS, RENDER_FRAMES)
        t_av = median_time(lambda: render_all(avatar), runs=3)
        avatar_line = (f"| render 640x360 with the BVH avatar beside the robot | {RENDER_FRAMES / t_av:.1f} "
                       "frames/s | >= 15 |\n")

    tracking = report.check("tracking_max").worst
    base_tracking = base_report.check("tracking_max").worst
    md = (
        "## Validation and rendering (`bench/bench_validate.py`)\n\n"
        f"Machine: {machine()}; {core}.\n\n"
        "Command: `.venv/bin/python -m bench.bench_validate`\n\n"
        f"Input: {SECONDS:g} s of {FPS:g} fps OP3 arm/head gesture ({traj.n_frames} frames, all checks "
        f"{'pass' if report.passed else 'FAIL'}), validated without rendering (replay in `mujoco.rollout`, "
        "then every check). Median of 5 runs (baseline: 3).\n\n"
        "| what | figure | target |\n|---|---|---|\n"
        f"| `load_robot('op3')`: YAML + MJCF compile + every check | {t_load * 1000:.1f} ms "
        "| MJCF loads < 0.5 s |\n"
        f"| build the simulation model (floor added) | {t_build * 1000:.1f} ms | - |\n"
        f"| validate 60 s, model timestep 4 ms, 20 solver iterations | {t_validate:.3f} s "
        f"({SECONDS / t_validate:.0f}x real time) | <= 1.5 s (>= 40x) |\n"
        f"| same, CPU time of the process (insensitive to other load) | {cpu_validate:.3f} s "
        f"({SECONDS / cpu_validate:.0f}x real time) | <= 1.5 s |\n"
        f"| baseline: same at 2 ms, 100 iterations (Menagerie's settings) | {t_base:.3f} s "
        f"({SECONDS / t_base:.0f}x real time) | - |\n"
        f"| speed-up over the baseline | {t_base / t_validate:.2f}x | - |\n"
        f"| worst tracking error, 4 ms vs 2 ms | {tracking:.2f} vs {base_tracking:.2f} deg | same verdict |\n"
        f"| render 640x360, no shadows/reflections (EGL/llvmpipe) | {render_fps:.1f} frames/s | >= 15 |\n"
        f"{avatar_line}"
    )
    print(md)
    write_section("validate", md)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"bench took {time.perf_counter() - t0:.1f} s")
