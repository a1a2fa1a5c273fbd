"""Self-collision from the robot's own MJCF geometry: signed distances between collision geoms that the
solved joints move relative to each other, with their gradients in those joints.

Why the MJCF: the geoms are what validation collides (``sim/checks/collision.py``), so the retargeter
keeps to the same shapes and the same pairs (``sim.checks.collision.candidate_pairs``: MuJoCo's filter,
``contype``/``conaffinity``, welds, parent/child but for the world, the MJCF's ``<exclude>`` pairs)
instead of hand-placed points and boxes. Distances come from MuJoCo's
``mj_geomDistance`` (negative inside), the gradient of distance ``d`` between the closest points
``p1`` (on geom 1) and ``p2`` is ``n^T (J(p1) - J(p2))`` with ``n = (p1 - p2) / d``, the point
Jacobians from MuJoCo's joint axes and anchors (``retarget.batched.point_jacobians``).
Joints the mapping does not solve stay at the hold pose (the legs at the standing pose).

A clearance (``margin``, metres) applies to every pair, overridden per body pair in the robot YAML's
``retarget.collision`` (see ``retarget.mapping.CollisionSettings``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)
from retarget.batched import point_jacobians
from retarget.errors import RetargetError
from retarget.mjcf_pose import joint_addresses, load_at_hold
from sim.checks.collision import candidate_pairs

_HINGE, _SLIDE = 3, 2
_CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = 3, 4, 5, 6  # mjtGeom
#: Sphere-test candidates from which on the bounding-capsule test runs: its numpy calls cost ~100 us,
#: about what it saves on 200 candidates (1-2 us of ``mj_geomDistance`` and loop each, half of them
#: dropped); a single pose has 10-40 (measured: ``near`` per pose 159 us without it, 346 with it).
CAPSULE_MIN = 200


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
        m, self.data = load_at_hold(mjcf, hold)
        self.model = m
        self.jids, self.qadr, self.dadr = joint_addresses(m, joints)
        self.hinge = m.jnt_type[self.jids] == _HINGE
        moved = np.zeros((m.nbody, len(self.jids)), dtype=bool)  # solved joint i moves body b
        jbody = m.jnt_bodyid[self.jids]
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
        g1s, g2s, marg = [], [], []
        for g1, g2 in candidate_pairs(m, floor_geom=-1):  # validation's filter (the world's geoms out)
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            if not (moved[b1] != moved[b2]).any():
                continue  # the solved joints never move them relative to each other
            g1s.append(g1)
            g2s.append(g2)
            marg.append(want.get((min(b1, b2), max(b1, b2)), default_margin))
        self.moved = moved
        self.g1 = np.array(g1s, dtype=np.int64)
        self.g2 = np.array(g2s, dtype=np.int64)
        self.margin = np.array(marg, dtype=np.float64)
        self.b1, self.b2 = m.geom_bodyid[self.g1], m.geom_bodyid[self.g2]
        self.rbound = m.geom_rbound[self.g1] + m.geom_rbound[self.g2]
        self._g1, self._g2 = self.g1.tolist(), self.g2.tolist()
        self._axis, self._half, self._radius = _bounding_capsules(m)
        self._limits: dict[float, tuple] = {}  # per reach: sphere test, limits as a list and an array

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
        return self.near_many(np.asarray(q, dtype=np.float64)[None], reach, with_grad)[1]

    def near_many(self, Q: np.ndarray, reach: float, with_grad: bool = True) -> tuple[np.ndarray, Proximity]:
        """``near`` for every row of ``Q`` (W, n_solved) at once: (frame index (k,), the pairs of all
        frames stacked in one ``Proximity``). MuJoCo runs per frame (kinematics, then
        ``mj_geomDistance`` on the pairs whose bounding spheres come within reach); the sphere test and
        the gradients run over all frames together, the gradient columns from the joint axes and
        anchors (a hinge's point Jacobian is ``axis x (p - anchor)``, a slide's its axis)."""
        mj, m, d = self._mj, self.model, self.data
        Q = np.asarray(Q, dtype=np.float64)
        W, n = Q.shape[0], len(self.qadr)
        gpos = np.empty((W, m.ngeom, 3))
        gmat = np.empty((W, m.ngeom, 9))
        axes = np.empty((W, n, 3)) if with_grad else None
        anchors = np.empty((W, n, 3)) if with_grad else None
        qpos = d.qpos
        for t in range(W):
            qpos[self.qadr] = Q[t]
            mj.mj_kinematics(m, d)
            gpos[t] = d.geom_xpos
            gmat[t] = d.geom_xmat
            if with_grad:
                axes[t], anchors[t] = d.xaxis[self.jids], d.xanchor[self.jids]
        v = gpos[:, self.g1] - gpos[:, self.g2]
        if reach not in self._limits:
            limit = self.margin + reach
            self._limits[reach] = (limit + self.rbound) ** 2, limit.tolist(), limit
        reach2, limits, limit = self._limits[reach]
        cand_t, cand_k = np.nonzero((v * v).sum(2) < reach2)  # centres closer than bounds + margin + reach
        if len(cand_t) >= CAPSULE_MIN:
            # then the bounding capsules (a box's or a capsule's long axis): half the spheres' candidates
            keep = self._capsule_gap(gpos, gmat, cand_t, cand_k) < limit[cand_k]
            cand_t, cand_k = cand_t[keep], cand_k[keep]
        g1, g2 = self._g1, self._g2
        fromto = np.empty((len(cand_t), 6))  # closest points per candidate (rows written by MuJoCo)
        dist = np.empty(len(cand_t))
        # mj_geomDistance reads only the geoms' poses: each frame's, copied back, instead of its kinematics
        # again (a copy is ~1 us, the kinematics 5-10)
        xpos, xmat = d.geom_xpos, d.geom_xmat
        held = W - 1  # the frame whose geom poses ``d`` holds
        for i, (t, k) in enumerate(zip(cand_t.tolist(), cand_k.tolist(), strict=True)):
            if t != held:
                xpos[:] = gpos[t]
                xmat[:] = gmat[t]
                held = t
            dist[i] = mj.mj_geomDistance(m, d, g1[k], g2[k], limits[k], fromto[i])
        if held != W - 1:  # ``d`` is left as the kinematics left it: at the last pose
            xpos[:] = gpos[W - 1]
            xmat[:] = gmat[W - 1]
        hit = dist < limit[cand_k]
        frame, idx, dist = cand_t[hit], cand_k[hit], dist[hit]
        grad = np.zeros((len(idx), n))
        if with_grad and len(idx):
            grad = self._gradients(fromto[hit], dist, gpos[frame, self.g1[idx]] - gpos[frame, self.g2[idx]],
                                   idx, axes[frame], anchors[frame])
        return frame, Proximity(idx, dist, self.margin[idx], grad)

    def _capsule_gap(self, gpos: np.ndarray, gmat: np.ndarray, t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """A lower bound on the distance of pair ``k`` at frame ``t`` (per candidate): the distance between
        the two geoms' bounding capsules (``_bounding_capsules``), from the closest points of their
        segments."""
        g1, g2 = self.g1[k], self.g2[k]
        a1 = gmat[t, g1].reshape(-1, 3, 3)[np.arange(len(t)), :, self._axis[g1]] * self._half[g1, None]
        a2 = gmat[t, g2].reshape(-1, 3, 3)[np.arange(len(t)), :, self._axis[g2]] * self._half[g2, None]
        p, q = gpos[t, g1] - a1, gpos[t, g2] - a2  # segment starts; directions 2 a1, 2 a2
        gap = _segment_distance(p, 2.0 * a1, q, 2.0 * a2) - self._radius[g1] - self._radius[g2]
        return gap - 1e-9  # rounding: a bound, never above the distance

    def _gradients(self, p12: np.ndarray, dist: np.ndarray, centres: np.ndarray, idx: np.ndarray,
                   axis: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """(k, n) d distance / d q from the closest points ``p12`` (k, 6), the signed distances, the
        geoms' centre offsets (the normal where the closest points coincide), the joints' axes/anchors."""
        P = p12.reshape(-1, 2, 3)  # (k, 2, 3): the two closest points, one "frame" per pair
        v = P[:, 0] - P[:, 1]
        nv = np.linalg.norm(v, axis=1)
        touching = nv < 1e-9  # the centres' direction stands in for the normal
        sign = np.where(touching | (dist >= 0), 1.0, -1.0)
        v = np.where(touching[:, None], centres, v)
        normal = sign[:, None] * v / np.maximum(np.linalg.norm(v, axis=1), 1e-12)[:, None]
        moves = np.stack([self.moved[self.b1[idx]], self.moved[self.b2[idx]]], axis=1)  # (k, 2, n)
        J = point_jacobians(P, axis, anchor, moves, self.hinge)  # (k, 2, 3, n)
        return np.einsum("ki,kin->kn", normal, J[:, 0] - J[:, 1])

    def clearance(self, q: np.ndarray) -> float:
        """Smallest (distance - margin) over every pair at ``q`` (positive: clear), 0.05 m at most."""
        return self.path_clearance(np.asarray(q, dtype=np.float64)[None])

    def path_clearance(self, Q: np.ndarray) -> float:
        """Smallest (distance - margin) over every pair at the poses ``Q`` (T, n_solved) and half-way
        between neighbours (what validation collides: a swing can pass through a geom between two
        frames), 0.05 m at most."""
        Q = np.asarray(Q, dtype=np.float64)
        poses = np.concatenate([Q, 0.5 * (Q[1:] + Q[:-1])]) if len(Q) > 1 else Q
        p = self.near_many(poses, 0.05, with_grad=False)[1]
        return min(float((p.distance - p.margin).min()) if len(p.pair) else 0.05, 0.05)


def _bounding_capsules(m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per geom of ``m``: (local axis index, half-length, radius) of a capsule around its frame origin
    that contains it: a capsule or cylinder itself, a box or an ellipsoid along its longest axis (a box's
    radius: the half-diagonal across it), anything else its bounding sphere (half-length 0)."""
    n = m.ngeom
    axis, half, radius = np.full(n, 2, dtype=np.int64), np.zeros(n), m.geom_rbound.astype(np.float64).copy()
    for g in range(n):
        t, size = int(m.geom_type[g]), m.geom_size[g]
        if t in (_CAPSULE, _CYLINDER):
            half[g], radius[g] = size[1], size[0]
        elif t in (_BOX, _ELLIPSOID):
            k = int(np.argmax(size))
            a, b = (size[i] for i in range(3) if i != k)
            axis[g], half[g] = k, size[k]
            radius[g] = float(np.hypot(a, b)) if t == _BOX else float(max(a, b))
    return axis, half, radius


def _segment_distance(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(k,) distances between segments ``p + s u`` and ``q + t v`` (s, t in [0, 1]), rows of (k, 3)
    arrays: the closest parameters of the infinite lines, clamped to the segments and re-projected
    (the standard clamped form; degenerate segments are points)."""
    r = p - q
    a, e, b = (u * u).sum(1), (v * v).sum(1), (u * v).sum(1)
    c, f = (u * r).sum(1), (v * r).sum(1)
    tiny = 1e-18
    den = a * e - b * b
    s_point = np.where(a > tiny, np.clip(-c / np.maximum(a, tiny), 0.0, 1.0), 0.0)  # closest s to q
    s = np.where(den > tiny, np.clip((b * f - c * e) / np.maximum(den, tiny), 0.0, 1.0), 0.0)
    s = np.where(e > tiny, s, s_point)  # the second segment is a point
    t = np.where(e > tiny, (b * s + f) / np.maximum(e, tiny), 0.0)
    # t outside [0, 1]: clamp it and take the closest s for that end
    s = np.where(t < 0.0, s_point, s)
    s = np.where(t > 1.0, np.where(a > tiny, np.clip((b - c) / np.maximum(a, tiny), 0.0, 1.0), 0.0), s)
    t = np.clip(t, 0.0, 1.0)
    w = r + u * s[:, None] - v * t[:, None]
    return np.sqrt((w * w).sum(1))
