"""Balance as a constraint of the whole-trajectory plan: the centre of mass over the feet, and a replay of
the plan in validation's simulator that tightens that bound where the robot would tip.

Why both: ToddlerBot's legs are position servos at upstream's gains (kp = P / 128): under a fast arm
swing the whole robot rocks on them, and the rocking, not where the arms end up, takes it over its
heels (docs/retarget.md, "ToddlerBot and balance"). A static bound alone (the centre of mass,
fixed-base kinematics, ``margin`` inside every edge of the support polygon) keeps each pose standing
but does not see that; the replay does. Where the simulated base tilts past ``tilt_deg``, the frames
before each such episode get a wider margin (the centre of mass kept nearer the middle of the feet, so
the strokes that swing it are smaller) and the clip is planned again, at most ``replans`` times.

The rows (one per support-polygon edge near the centre of mass, per frame) have the collision rows'
format (``retarget.optimise``): frame index, gradient in the solved joints, lower bound, from MuJoCo's
``mj_jacSubtreeCom`` at the linearisation point. The support polygon is the convex hull of the lowest
collision geoms' contact points (the soles) at the hold pose (legs at the standing pose). Only a
floating base may ask for balance. The replay needs the whole plan, so the live path (a receding horizon
over its look-ahead) plays the causal limiter for a robot whose balance has ``tilt_deg``
(``offline_only``).

Robot YAML (``retarget.balance``; absent: no balance rows)::

    balance:
      margin: 0.02          # m: centre of mass this far inside every edge of the support polygon
      tilt_deg: 8           # optional: replay the plan, replan where the base tilts past this
      replans: 3            # at most this many replans (with tilt_deg)
      margin_step: 0.01     # m: margin added per replan to the frames before each tilt episode
      lookback_s: 1.0       # those frames: this long before the episode's first tilted frame
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)
from embody.yamlconf import Problems, Section
from retarget.errors import RetargetError
from retarget.mjcf_pose import joint_addresses, load_at_hold

#: Edges farther than margin + REACH (m) from the centre of mass at the linearisation point get no row.
REACH = 0.03
#: Geoms whose lowest point is within this (m) of the robot's lowest count as soles.
SOLE_TOL = 0.002
_FREE = 0


@dataclass(frozen=True)
class BalanceSettings:
    """``retarget.balance`` (see the module docstring)."""

    margin: float = 0.02
    tilt_deg: float | None = None
    replans: int = 3
    margin_step: float = 0.01
    lookback_s: float = 1.0


def parse_balance(raw: Any, source: str, where: str = "retarget.balance") -> BalanceSettings | None:
    """The checked ``retarget.balance`` sub-mapping (None when absent); unknown keys and out-of-range
    values are a ``RetargetError`` naming the key path."""
    if raw is None:
        return None
    problems = Problems(source, RetargetError)
    sec = Section(problems, raw, where, allow_none=False)
    d = BalanceSettings()
    out = BalanceSettings(
        margin=sec.number("margin", d.margin, lo=0.0, hi=0.2, unit="m"),
        tilt_deg=sec.number("tilt_deg", None, lo=0.0, hi=90.0, lo_open=True, unit="deg"),
        replans=sec.integer("replans", d.replans, lo=0, hi=20),
        margin_step=sec.number("margin_step", d.margin_step, lo=0.0, hi=0.1, lo_open=True, unit="m"),
        lookback_s=sec.number("lookback_s", d.lookback_s, lo=0.0, hi=10.0, lo_open=True, unit="s"),
    )
    sec.finish()
    problems.raise_if_any()
    return out


def _sole_points(m, d, geoms: list[int]) -> np.ndarray:
    """World points (k, 3) of each collision geom's lowest face/point (boxes: their corners)."""
    import mujoco

    pts = []
    for g in geoms:
        t = int(m.geom_type[g])
        R = d.geom_xmat[g].reshape(3, 3)
        if t == int(mujoco.mjtGeom.mjGEOM_BOX):
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3) * m.geom_size[g]
            pts.append(d.geom_xpos[g] + corners @ R.T)
        elif t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            pts.append(d.geom_xpos[g] - [0.0, 0.0, m.geom_size[g][0]])
        elif t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            ends = d.geom_xpos[g] + np.outer([-1.0, 1.0], R[:, 2] * m.geom_size[g][1])
            pts.append(ends - [0.0, 0.0, m.geom_size[g][0]])
        elif t == int(mujoco.mjtGeom.mjGEOM_MESH):
            adr, num = int(m.mesh_vertadr[m.geom_dataid[g]]), int(m.mesh_vertnum[m.geom_dataid[g]])
            pts.append(d.geom_xpos[g] + m.mesh_vert[adr:adr + num] @ R.T)
    return np.vstack(pts) if pts else np.zeros((0, 3))


class CentreOfMass:
    """The whole robot's centre of mass and its Jacobian in the solved joints (fixed-base kinematics,
    the root as in the MJCF, held joints at the hold pose), and the support polygon of the soles."""

    def __init__(self, mjcf: str | Path, joints: list[str], hold: dict[str, float], where: str):
        import mujoco
        from scipy.spatial import ConvexHull

        self._mj = mujoco
        m, self.data = load_at_hold(mjcf, hold)
        self.model = m
        _, self.qadr, self.dadr = joint_addresses(m, joints)
        free = [j for j in range(m.njnt) if int(m.jnt_type[j]) == _FREE]
        self.root = int(m.jnt_bodyid[free[0]]) if free else 1
        mujoco.mj_kinematics(m, self.data)
        geoms = [g for g in range(m.ngeom)
                 if m.geom_bodyid[g] != 0 and (m.geom_contype[g] or m.geom_conaffinity[g])]
        low = {g: _sole_points(m, self.data, [g]) for g in geoms}
        floor = min(p[:, 2].min() for p in low.values() if len(p))
        sole = np.vstack([p[p[:, 2] <= floor + SOLE_TOL] for p in low.values() if len(p)])
        try:
            hull = ConvexHull(sole[:, :2])
        except Exception:  # noqa: BLE001  (qhull's own error: the soles span no area)
            raise RetargetError(f"{where}.balance: the lowest collision geoms of {Path(mjcf).name} at the "
                                "standing pose span no support polygon") from None
        self.polygon = sole[hull.vertices, :2]  # (k, 2) counter-clockwise
        self.edges = hull.equations  # (k, 3): a . p + b <= 0 inside, |a| = 1
        self._jac = np.zeros((3, m.nv))

    def com(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(xy (2,), d xy / d q (2, n_solved)) at solved-joint pose ``q``."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[self.qadr] = q
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_jacSubtreeCom(m, d, self._jac, self.root)
        return d.subtree_com[self.root][:2].copy(), self._jac[:2, self.dadr].copy()

    def inside(self, q: np.ndarray) -> float:
        """Distance (m) of the centre of mass inside the nearest polygon edge (negative: outside)."""
        c, _ = self.com(q)
        return float(-(self.edges[:, :2] @ c + self.edges[:, 2]).max())

    def rows(self, qbar: np.ndarray, margin: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """Linearised rows ``grad . q_t >= lo`` keeping the centre of mass ``margin[t]`` inside every
        polygon edge within reach, for the frames of ``qbar`` (W, n): ((frame, grad), lo)."""
        a, b = self.edges[:, :2], self.edges[:, 2]
        frames, grads, lo = [], [], []
        for t in range(qbar.shape[0]):
            c, J = self.com(qbar[t])
            gap = a @ c + b  # <= 0 inside
            near = np.nonzero(gap > -margin[t] - REACH)[0]
            if not len(near):
                continue
            g = -(a[near] @ J)
            frames.append(np.full(len(near), t))
            grads.append(g)
            lo.append(margin[t] + gap[near] + g @ qbar[t])
        if not frames:
            return (np.zeros(0, dtype=np.int64), np.zeros((0, len(self.qadr)))), np.zeros(0)
        return (np.concatenate(frames), np.concatenate(grads)), np.concatenate(lo)


class Balance:
    """What the optimiser asks per window: the centre-of-mass rows, with a margin per frame of the clip
    (``settings.margin``, plus what the replay added before a tilt: ``extra``)."""

    def __init__(self, com: CentreOfMass, settings: BalanceSettings):
        self.com_model = com
        self.settings = settings
        self.extra = np.zeros(0)  # (T,) m added per clip frame by ``plan_balanced``

    def margins(self, first: int, count: int) -> np.ndarray:
        """(count,) margins of clip frames ``first ..`` (frames past the clip take the last one's)."""
        out = np.full(count, self.settings.margin)
        if len(self.extra):
            idx = np.minimum(np.arange(first, first + count), len(self.extra) - 1)
            out += self.extra[idx]
        return out

    def rows(self, qbar: np.ndarray, first: int) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """The rows for a window whose frame 0 is clip frame ``first`` (``CentreOfMass.rows``)."""
        return self.com_model.rows(qbar, self.margins(first, qbar.shape[0]))


def balance_for(prep) -> Balance | None:
    """The prepared robot's balance constraint (``pipeline.Prepared``), or None where its ``retarget``
    section has no ``balance``."""
    settings = getattr(prep.mapping, "balance", None)
    if settings is None:
        return None
    where = prep.spec.path.name if getattr(prep.spec, "path", None) else prep.spec.name
    if getattr(prep.spec, "base", "floating") != "floating":
        raise RetargetError(f"{where}: retarget.balance: the robot's base is {prep.spec.base} (balance is "
                            "for a floating base standing on its feet); remove the section")
    com = CentreOfMass(prep.spec.mjcf, list(prep.mapping.joints),
                       dict(zip(prep.names, prep.hold, strict=True)), f"{where}: retarget")
    return Balance(com, settings)


@dataclass
class BalanceRecord:
    """What the replay loop did: replans, the frames whose margin it widened, the simulated tilt."""

    replans: int = 0
    widened_frames: int = 0
    max_extra_margin_m: float = 0.0
    max_tilt_deg: float | None = None  # of the last replay (None: no replay)
    tilt_frame: int | None = None  # where the last replay still tilted past tilt_deg (None: it did not)

    def to_dict(self) -> dict:
        return {"replans": self.replans, "widened_frames": self.widened_frames,
                "max_extra_margin_m": round(self.max_extra_margin_m, 6),
                "max_tilt_deg": None if self.max_tilt_deg is None else round(self.max_tilt_deg, 3),
                "tilt_frame": self.tilt_frame}


def simulated_tilt(spec, q: np.ndarray, fps: float) -> np.ndarray:
    """(T,) degrees: the base's tilt from vertical at each frame when validation replays ``q`` (T, n, the
    spec's joint order) in MuJoCo with the robot's actuators (``sim.validate``: the same replay, held
    joints, settle and velocity feedforward as ``embody validate``)."""
    from embody.trajectory import Trajectory
    from sim.checks.balance import floor_series
    from sim.validate import validate

    report = validate(spec, Trajectory(tuple(spec.joint_names), q, fps), source="plan")
    rep = report.replay
    if rep is None or rep.unstable_step is not None:
        return np.full(len(q), 180.0)
    tilt, _, _ = floor_series(rep.sim.model, rep.qpos, rep.sim.root_body, rep.sim.floor_geom)
    return tilt


def plan_balanced(opt, goal: np.ndarray, start: np.ndarray, full: Any, fps: float):
    """``opt.run(goal, start)`` (a ``TrajectoryOptimiser``), then, where the robot's balance has
    ``tilt_deg``: replay the plan (``simulated_tilt``); while the base tilts past it, widen the margin by
    ``margin_step`` over ``lookback_s`` before the first frame of each tilt episode and plan again (at
    most ``replans`` times; each replan solves again only the windows from the first widened frame on,
    ``TrajectoryOptimiser.run``'s ``reuse``). ``full(q)`` -> (T, n) every joint of the robot for solved
    joints ``q`` (the held ones at their pose). Returns (q, the OptimiseInfo of all the plans' solves; its
    ``balance``: the record)."""
    q, info = opt.run(goal, start)
    bal = opt.balance
    if bal is None or bal.settings.tilt_deg is None:
        return q, info
    st = bal.settings
    T = len(q)
    bal.extra = np.zeros(T)
    rec = BalanceRecord()
    back = int(round(st.lookback_s * fps))
    while True:
        tilt = simulated_tilt(opt.prep.spec, full(q), fps)
        rec.max_tilt_deg = float(tilt.max())
        bad = np.nonzero(tilt > st.tilt_deg)[0]
        rec.tilt_frame = int(bad[0]) if len(bad) else None
        if not len(bad) or rec.replans >= st.replans:
            break
        firsts = bad[np.diff(bad, prepend=-2) > 1]  # each tilt episode's first frame
        for k in firsts:
            bal.extra[max(0, int(k) - back):int(k) + 1] += st.margin_step
        rec.replans += 1
        # the windows before the first widened frame see nothing new: kept, not solved again
        q, info = opt.run(goal, start, reuse=(q, max(0, int(firsts[0]) - back), info))
    rec.widened_frames = int((bal.extra > 0).sum())
    rec.max_extra_margin_m = float(bal.extra.max())
    bal.extra = np.zeros(0)
    info.balance = rec.to_dict()
    return q, info


def offline_only(mapping) -> str | None:
    """Why a mapping's plan cannot run online (None: it can). A balance that needs the replay
    (``tilt_deg``) needs the whole plan: a receding horizon has only its look-ahead, and the rows alone
    did not keep ToddlerBot standing (twh_sample1 with a 20-frame look-ahead tipped over, 93.5 deg), so the
    live path plays the causal limiter for such a robot."""
    bal = getattr(mapping, "balance", None)
    if bal is not None and bal.tilt_deg is not None:
        return "the robot's retarget.balance replays the whole plan"
    return None
