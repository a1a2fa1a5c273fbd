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
    if d.ncon == 0:
        return []
    g1, g2, dist = d.contact.geom1, d.contact.geom2, d.contact.dist
    b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
    keep = (g1 != floor_geom) & (g2 != floor_geom) & (b1 != 0) & (b2 != 0)
    return [(int(a), int(b), float(-x)) for a, b, x in zip(b1[keep], b2[keep], dist[keep], strict=True)]


def check(
    m: mujoco.MjModel, poses: dict[str, np.ndarray], floor_geom: int, tolerance_mm: float,
    n_frames: int | None = None, frames_of: dict[str, np.ndarray] | None = None,
) -> CheckResult:
    """``poses``: label -> (N, nq) full qpos; ``frames_of[label]`` gives the frame each row belongs to
    (default: row k is frame k). Fails on any contact deeper than ``tolerance_mm``."""
    d = mujoco.MjData(m)
    frames_of = frames_of or {}
    if n_frames is None:
        n_frames = len(next(iter(poses.values())))
    depth = np.zeros(n_frames)
    pairs: dict[tuple[str, str], dict] = {}
    for label, qs in poses.items():
        rows = frames_of.get(label, np.arange(len(qs)))
        for k, q in zip(rows.tolist(), qs, strict=True):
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


def candidate_pairs(m: mujoco.MjModel, floor_geom: int) -> list[tuple[int, int]]:
    """Robot geom pairs that MuJoCo's collision filter lets touch: compatible contype/conaffinity, on
    bodies that are neither welded together, parent and child (the world excepted: a body welded to the
    world, a fixed base, still touches its children), nor ``<exclude>``d. The one copy of the filter:
    the retargeter's clearance pairs are these too (``retarget.collision``). ``floor_geom``: -1 for none."""
    excluded = {int(s) for s in m.exclude_signature}
    weld, parent = m.body_weldid, m.body_parentid
    geoms = [g for g in range(m.ngeom) if g != floor_geom and m.geom_bodyid[g] != 0
             and (m.geom_contype[g] or m.geom_conaffinity[g])]
    pairs = []
    for i, g1 in enumerate(geoms):
        for g2 in geoms[i + 1:]:
            ct, ca = m.geom_contype, m.geom_conaffinity
            if not (ct[g1] & ca[g2] or ct[g2] & ca[g1]):
                continue
            w1, w2 = int(weld[m.geom_bodyid[g1]]), int(weld[m.geom_bodyid[g2]])
            if w1 == w2 or (w2 and int(weld[parent[w1]]) == w2) or (w1 and int(weld[parent[w2]]) == w1):
                continue
            b1, b2 = sorted((int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])))
            if (b1 << 16) + b2 in excluded or (b2 << 16) + b1 in excluded:
                continue
            pairs.append((g1, g2))
    return pairs


def closest_pairs(
    m: mujoco.MjModel, qpos: np.ndarray, floor_geom: int, n_pairs: int = 6, distmax: float = 0.1,
) -> dict[tuple[str, str], np.ndarray]:
    """The ``n_pairs`` body pairs that come closest over ``qpos`` (F, nq): (body, body) -> (F,) distance
    in m between their nearest geoms (negative: penetration; capped at ``distmax``), closest first."""
    pairs = candidate_pairs(m, floor_geom)
    d = mujoco.MjData(m)
    fromto = np.zeros(6)
    by_body: dict[tuple[str, str], np.ndarray] = {}
    keys = [tuple(sorted((m.body(int(m.geom_bodyid[a])).name, m.body(int(m.geom_bodyid[b])).name)))
            for a, b in pairs]
    for key in dict.fromkeys(keys):  # the MJCF's pair order, so ties rank the same in every run
        by_body[key] = np.full(len(qpos), distmax)
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for (a, b), key in zip(pairs, keys, strict=True):
            dist = mujoco.mj_geomDistance(m, d, a, b, distmax, fromto)
            if dist < by_body[key][k]:
                by_body[key][k] = dist
    order = sorted(by_body, key=lambda key: (float(by_body[key].min()), key))  # ties: by name
    return {key: by_body[key] for key in order[:n_pairs]}
