"""Self-collision from the robot's own MJCF geometry: signed distances between collision geoms that the
solved joints move relative to each other, with their gradients in those joints.

Why the MJCF: the geoms are what validation collides (``sim/checks/collision.py``), so the retargeter
keeps to the same shapes and the same filter (``contype``/``conaffinity``, parent/child welds, the
MJCF's ``<exclude>`` pairs) instead of hand-placed points and boxes. Distances come from MuJoCo's
``mj_geomDistance`` (negative inside), the gradient of distance ``d`` between the closest points
``p1`` (on geom 1) and ``p2`` is ``n^T (J(p1) - J(p2))`` with ``n = (p1 - p2) / d``, from ``mj_jac``.
Joints the mapping does not solve stay at the hold pose (the legs at the standing pose).

A clearance (``margin``, metres) applies to every pair, overridden per body pair in the robot YAML's
``retarget.collision`` (see ``retarget.mapping.CollisionSettings``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)
from retarget.errors import RetargetError

_HINGE, _SLIDE = 3, 2


@dataclass(frozen=True)
class Proximity:
    """Pairs within reach of their margin at one pose: distance, margin and gradient per pair."""

    pair: np.ndarray  # (k,) pair indices
    distance: np.ndarray  # (k,) signed distance (m)
    margin: np.ndarray  # (k,) required clearance (m)
    grad: np.ndarray  # (k, n_solved) d distance / d q


class SelfCollision:
    """The MJCF's collision geoms, the pairs the solved joints can bring together, their margins."""

    def __init__(self, mjcf: str | Path, joints: list[str], hold: dict[str, float],
                 margins: dict[tuple[str, str], float], default_margin: float, where: str):
        import mujoco

        self._mj = mujoco
        try:
            m = mujoco.MjModel.from_xml_path(str(mjcf))
        except ValueError as exc:
            raise RetargetError(f"{mjcf}: cannot load the robot model ({str(exc).splitlines()[0]})") from None
        self.model, self.data = m, mujoco.MjData(m)
        for name, value in hold.items():
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid >= 0 and int(m.jnt_type[jid]) in (_HINGE, _SLIDE):
                self.data.qpos[m.jnt_qposadr[jid]] = value
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids], dtype=np.int64)
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids], dtype=np.int64)
        moved = np.zeros((m.nbody, len(jids)), dtype=bool)  # solved joint i moves body b
        jbody = m.jnt_bodyid[jids]
        for b in range(m.nbody):
            a = b
            while a > 0:
                moved[b] |= jbody == a
                a = int(m.body_parentid[a])
        names = {m.body(b).name: b for b in range(m.nbody)}
        for pair in margins:
            for body in pair:
                if body not in names:
                    raise RetargetError(
                        f"{where}.collision.pairs: {body!r} is not a body of {Path(mjcf).name}")
        want = {tuple(sorted((names[a], names[b]))): v for (a, b), v in margins.items()}
        excluded = {int(s) for s in m.exclude_signature}
        g1s, g2s, marg = [], [], []
        geoms = [g for g in range(m.ngeom)
                 if m.geom_bodyid[g] != 0 and (m.geom_contype[g] or m.geom_conaffinity[g])]
        weld, parent = m.body_weldid, m.body_parentid
        for i, g1 in enumerate(geoms):
            for g2 in geoms[i + 1:]:
                b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
                w1, w2 = int(weld[b1]), int(weld[b2])
                if w1 == w2 or int(weld[parent[w1]]) == w2 or int(weld[parent[w2]]) == w1:
                    continue  # MuJoCo's filter: same weld or parent/child
                ct, ca = m.geom_contype, m.geom_conaffinity
                if not ((ct[g1] & ca[g2]) or (ct[g2] & ca[g1])):
                    continue
                lo, hi = min(b1, b2), max(b1, b2)
                if ((lo << 16) + hi) in excluded or ((hi << 16) + lo) in excluded:
                    continue
                if not (moved[b1] != moved[b2]).any():
                    continue  # the solved joints never move them relative to each other
                g1s.append(g1)
                g2s.append(g2)
                marg.append(want.get((lo, hi), default_margin))
        self.g1 = np.array(g1s, dtype=np.int64)
        self.g2 = np.array(g2s, dtype=np.int64)
        self.margin = np.array(marg, dtype=np.float64)
        self.b1, self.b2 = m.geom_bodyid[self.g1], m.geom_bodyid[self.g2]
        self.rbound = m.geom_rbound[self.g1] + m.geom_rbound[self.g2]
        self._jac = np.zeros((3, m.nv))
        self._fromto = np.zeros(6)

    @property
    def n_pairs(self) -> int:
        return len(self.g1)

    def pair_bodies(self, k: int) -> tuple[str, str]:
        m = self.model
        return m.body(int(self.b1[k])).name, m.body(int(self.b2[k])).name

    def set(self, q: np.ndarray) -> None:
        self.data.qpos[self.qadr] = q
        self._mj.mj_kinematics(self.model, self.data)

    def near(self, q: np.ndarray, reach: float, with_grad: bool = True) -> Proximity:
        """Pairs whose distance at solved-joint pose ``q`` is below margin + ``reach`` (bounding spheres
        first, then ``mj_geomDistance`` on the rest), with gradients when ``with_grad``."""
        mj, m, d = self._mj, self.model, self.data
        self.set(q)
        gap = np.linalg.norm(d.geom_xpos[self.g1] - d.geom_xpos[self.g2], axis=1) - self.rbound
        cand = np.nonzero(gap < self.margin + reach)[0]
        n = len(self.qadr)
        ks, ds, gs = [], [], []
        if len(cand) and with_grad:
            mj.mj_comPos(m, d)
        for k in cand.tolist():
            limit = float(self.margin[k] + reach)
            dist = mj.mj_geomDistance(m, d, int(self.g1[k]), int(self.g2[k]), limit, self._fromto)
            if dist >= limit:
                continue
            ks.append(k)
            ds.append(dist)
            if not with_grad:
                continue
            p1, p2 = self._fromto[:3].copy(), self._fromto[3:].copy()
            v = p1 - p2
            nv = float(np.linalg.norm(v))
            if nv < 1e-9:  # touching: the centres' direction stands in for the normal
                v = d.geom_xpos[self.g1[k]] - d.geom_xpos[self.g2[k]]
                nv, sign = float(np.linalg.norm(v)), 1.0
            else:
                sign = 1.0 if dist >= 0 else -1.0
            normal = sign * v / max(nv, 1e-12)
            mj.mj_jac(m, d, self._jac, None, p1, int(self.b1[k]))
            j1 = self._jac[:, self.dadr].copy()
            mj.mj_jac(m, d, self._jac, None, p2, int(self.b2[k]))
            gs.append(normal @ (j1 - self._jac[:, self.dadr]))
        idx = np.array(ks, dtype=np.int64)
        grad = np.array(gs, dtype=np.float64).reshape(-1, n) if with_grad else np.zeros((len(ks), n))
        return Proximity(idx, np.array(ds, dtype=np.float64), self.margin[idx], grad)

    def clearance(self, q: np.ndarray) -> float:
        """Smallest (distance - margin) over every pair at ``q`` (positive: clear), 0.05 m at most."""
        p = self.near(q, 0.05, with_grad=False)
        return float((p.distance - p.margin).min()) if len(p.pair) else 0.05
