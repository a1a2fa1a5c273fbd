"""Self-collision: contact between robot bodies that are not parent and child, deeper than a tolerance.

Checked on the *commanded* poses (what the motion asks for; in the dynamic replay the contact forces
would push the limbs apart and hide it) and on the *achieved* poses of the replay. MuJoCo's collision
filter already skips parent/child pairs and the MJCF's ``<exclude>`` pairs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.checks import MAX_FRAMES_LISTED, CheckResult, bad_frames


def self_contacts(m: mujoco.MjModel, d: mujoco.MjData, floor_geom: int) -> list[tuple[int, int, float]]:
    """(body1, body2, penetration m) of every robot-robot contact in ``d`` (after mj_collision)."""
    out = []
    for i in range(d.ncon):
        c = d.contact[i]
        if c.geom1 == floor_geom or c.geom2 == floor_geom:
            continue
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        if b1 == 0 or b2 == 0:
            continue
        out.append((b1, b2, float(-c.dist)))
    return out


def check(
    m: mujoco.MjModel, poses: dict[str, np.ndarray], floor_geom: int, tolerance_mm: float
) -> CheckResult:
    """``poses``: label -> (T, nq) full qpos per frame; fails on any contact deeper than ``tolerance_mm``."""
    d = mujoco.MjData(m)
    n_frames = len(next(iter(poses.values())))
    depth = np.zeros(n_frames)
    pairs: dict[tuple[str, str], dict] = {}
    for label, qs in poses.items():
        for k, q in enumerate(qs):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for b1, b2, pen in self_contacts(m, d, floor_geom):
                depth[k] = max(depth[k], pen)
                if pen * 1000.0 <= tolerance_mm:
                    continue
                key = tuple(sorted((m.body(b1).name, m.body(b2).name)))
                entry = pairs.setdefault(key, {"bodies": list(key), "first_frame": k, "frames": set(),
                                               "max_penetration_mm": 0.0, "in": set()})
                entry["frames"].add(k)
                entry["in"].add(label)
                entry["max_penetration_mm"] = max(entry["max_penetration_mm"], round(pen * 1000.0, 3))
    depth_mm = depth * 1000.0
    first, frames, count = bad_frames(depth_mm > tolerance_mm)
    pair_list = []
    for entry in sorted(pairs.values(), key=lambda e: e["first_frame"]):
        fr = sorted(entry["frames"])
        pair_list.append({**entry, "frames": fr[:MAX_FRAMES_LISTED], "n_frames": len(fr),
                          "in": sorted(entry["in"])})
    return CheckResult(
        "self_collision", first is None, round(float(depth_mm.max()) if n_frames else 0.0, 4), tolerance_mm,
        "mm penetration", first, frames, True, {"n_bad_frames": count, "pairs": pair_list},
    )
