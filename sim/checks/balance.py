"""Floating base: the robot stays upright on its feet (tilt, feet on the floor, no sliding, no fall).

The feet are whatever bodies touch the floor at the start of the replay (no robot-specific names).
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.checks import CheckResult, bad_frames, threshold_check


def floor_contacts(m: mujoco.MjModel, d: mujoco.MjData, floor_geom: int) -> set[int]:
    """Bodies touching the floor geom in ``d`` (after mj_collision)."""
    if d.ncon == 0:
        return set()
    g1, g2 = d.contact.geom1, d.contact.geom2
    other = np.concatenate([g2[g1 == floor_geom], g1[g2 == floor_geom]])
    return {int(b) for b in m.geom_bodyid[other]}


def floor_series(
    m: mujoco.MjModel, qpos: np.ndarray, root_body: int, floor_geom: int,
) -> tuple[np.ndarray, list[set[int]], np.ndarray]:
    """Per frame of ``qpos`` (F, nq): the root's tilt (deg from vertical), the bodies on the floor, and
    every body's xy position (F, nbody, 2)."""
    d = mujoco.MjData(m)
    n = len(qpos)
    tilt = np.zeros(n)
    touching: list[set[int]] = []
    xy = np.zeros((n, m.nbody, 2))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        z = d.xmat[root_body].reshape(3, 3)[:, 2]
        tilt[k] = np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0)))
        touching.append(floor_contacts(m, d, floor_geom))
        xy[k] = d.xpos[:, :2]
    return tilt, touching, xy


def check(
    m: mujoco.MjModel, qpos: np.ndarray, root_body: int, floor_geom: int, *, tilt_max_deg: float,
    slide_max_mm: float, contact_min_share: float,
) -> list[CheckResult]:
    n = len(qpos)
    tilt, touching, xy = floor_series(m, qpos, root_body, floor_geom)
    feet = touching[0] if touching else set()
    names = [m.body(b).name for b in sorted(feet)]
    off_feet = np.array([bool(t - feet) for t in touching])  # something other than a foot on the floor
    feet_down = np.array([feet <= t for t in touching]) if feet else np.zeros(n, dtype=bool)
    tilt_res = threshold_check("tilt", tilt, tilt_max_deg, "deg from vertical")
    first_fall, fall_frames, n_fall = bad_frames(off_feet)
    if first_fall is not None:
        tilt_res.passed = False
        tilt_res.first_bad_frame = min(first_fall, tilt_res.first_bad_frame or first_fall)
        tilt_res.details["fell"] = {"first_frame": first_fall, "n_frames": n_fall,
                                    "bodies": sorted({m.body(b).name for t in touching for b in t - feet})}
    share = float(feet_down.mean()) if n else 1.0
    first, frames, count = bad_frames(~feet_down)
    contact_res = CheckResult(
        "feet_contact", bool(feet) and share >= contact_min_share, round(share, 6), contact_min_share,
        "share of frames", first, frames, True, {"n_bad_frames": count, "feet": names},
    )
    slide = np.zeros(n)
    for b in feet:
        slide = np.maximum(slide, np.linalg.norm(xy[:, b] - xy[0, b], axis=1) * 1000.0)
    slide_res = threshold_check("foot_slide", slide, slide_max_mm, "mm", feet=names)
    return [tilt_res, contact_res, slide_res]
