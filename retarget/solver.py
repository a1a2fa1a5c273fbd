"""Per-frame inverse kinematics on the robot's own MJCF: damped least squares with box bounds.

Why not a general QP (``mink`` + a QP solver): the problem per frame is tiny (8-13 joints, a few
3-vector residuals) and the only inequality constraints are the joint bounds, so a Levenberg-Marquardt
step with an active set on the bounds gives the same optimum for a fraction of the cost; warm-started
from the previous frame it needs 1-4 steps. Measured in ``bench/bench_retarget.py``.

The MJCF is the single source of truth for the kinematics: it is compiled without geoms or meshes
(only bodies, joints and sites matter here), positions and Jacobians come from ``mj_kinematics`` (body
poses, joint axes and anchors), and nothing about any particular robot is written in this file.

Objective per frame (all residuals expressed in the robot's frame body, see ``calibration``)::

    sum_terms w_k |r_k(q)|^2 + w_posture |q - q_rest|^2 + w_continuity |q - q_prev|^2
        + w_keep_out sum max(0, margin - sdf_box(p))^2 + w_apart sum max(0, d_min - |p_a - p_b|)^2,
    lower <= q <= upper
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)
from retarget.errors import RetargetError
from retarget.mapping import RetargetMapping


def _clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``np.clip`` without its dispatch overhead (hot path, a few microseconds per call)."""
    return np.minimum(np.maximum(x, lo), hi)



def load_kinematic_model(mjcf: str | Path):
    """Compile ``mjcf`` with every geom and mesh removed: kinematics only, fast, needs no mesh files."""
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(str(mjcf))
        for geom in list(spec.geoms):
            spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
        spec.compiler.boundmass = 1e-6
        spec.compiler.boundinertia = 1e-9
        return spec.compile()
    except (ValueError, RuntimeError, FileNotFoundError) as exc:
        raise RetargetError(f"{mjcf}: cannot load the robot model ({str(exc).splitlines()[0]})") from None


_MOVING_JOINTS = (3, 2)  # mjJNT_HINGE, mjJNT_SLIDE
#: Step halvings allowed when self-collision penalties are active.
BACKTRACKS = 4
#: After a step smaller than this (rad) from a pose clear of the body, later steps in the same frame
#: skip the self-collision rows (a point moves < 3 mm per 0.01 rad on the OP3's 26 cm arm).
SMALL_STEP = 0.01


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix; exact near 0 and near pi (scalar math: it is hot)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    cos = min(1.0, max(-1.0, (r00 + r11 + r22 - 1.0) * 0.5))
    angle = math.acos(cos)
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    if angle < 1e-6:
        return np.array([0.5 * wx, 0.5 * wy, 0.5 * wz])
    if math.pi - angle < 1e-4:
        # axis from the symmetric part: (R + I) / 2 = a a^T at angle pi
        B = (np.asarray(R) + np.eye(3)) * 0.5
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / math.sqrt(max(B[k, k], 1e-12))
        if axis @ np.array([wx, wy, wz]) < 0:
            axis = -axis
        return axis * angle
    f = angle / (2.0 * math.sin(angle))
    return np.array([wx * f, wy * f, wz * f])


def _spd_solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve H x = g for a symmetric positive definite H (LAPACK dposv: no Python-side checks)."""
    _, x, info = _dposv(H, g)
    if info != 0:
        return np.linalg.lstsq(H, g, rcond=None)[0]
    return x


class RobotKinematics:
    """The robot's MJCF compiled for kinematics, with the mapping's points, frames and solved joints.

    Point Jacobians come from MuJoCo's joint axes and anchors after ``mj_kinematics`` (a hinge's
    column is ``axis x (p - anchor)``, a slide's its axis: what ``mj_jac`` returns); rotational ones
    are the hinge axes themselves (``xaxis``; a slide's column is zero), what ``mj_jacBody`` returns,
    without needing a second pass.
    """

    def __init__(self, mjcf: str | Path, mapping: RetargetMapping):
        import mujoco

        self._mj = mujoco
        self.mjcf = Path(mjcf)
        self.model = load_kinematic_model(mjcf)
        self.data = mujoco.MjData(self.model)
        m = self.model
        where = f"{mapping.source}: retarget"
        jids, qadr = [], []
        for name in mapping.joints:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise RetargetError(f"{where}.joints: {name!r} is not a joint of {self.mjcf.name}")
            if int(m.jnt_type[jid]) not in _MOVING_JOINTS:
                raise RetargetError(
                    f"{where}.joints: {name!r} in {self.mjcf.name} is not a hinge or slide joint"
                )
            jids.append(jid)
            qadr.append(int(m.jnt_qposadr[jid]))
        self.jids = np.array(jids, dtype=np.int64)
        self.qadr = np.array(qadr, dtype=np.int64)
        self.hinge = np.array([int(m.jnt_type[j]) == _MOVING_JOINTS[0] for j in jids], dtype=bool)
        self.n = len(jids)
        # anc[b, i]: solved joint i moves body b (it sits on b or on one of b's ancestors).
        self.anc = np.zeros((m.nbody, self.n), dtype=bool)
        jbody = m.jnt_bodyid[self.jids]
        for b in range(m.nbody):
            a = b
            while a > 0:
                self.anc[b] |= jbody == a
                a = int(m.body_parentid[a])
        self.point_names = list(mapping.points)
        self.point_index = {n: i for i, n in enumerate(self.point_names)}
        bodies, local = [], []
        for name, p in mapping.points.items():
            if p.site is not None:
                sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, p.site)
                if sid < 0:
                    raise RetargetError(f"{where}.points.{name}: no site {p.site!r} in {self.mjcf.name}")
                bodies.append(int(m.site_bodyid[sid]))
                local.append(np.array(m.site_pos[sid]))
            else:
                bodies.append(self.body_id(p.body, f"{where}.points.{name}"))
                local.append(p.pos)
        self.point_body = np.array(bodies, dtype=np.int64)
        self.point_local = np.array(local, dtype=np.float64).reshape(-1, 3)
        self._local_col = self.point_local[:, :, None]
        self.frame_body = self.body_id(mapping.frame_body, f"{where}.frame")
        self.dadr = np.array([int(m.jnt_dofadr[j]) for j in jids], dtype=np.int64)
        self.data.qpos[:] = m.qpos0
        # views of MuJoCo's arrays (fixed buffers of ``data``), read on the hot path
        self._qpos, self._xpos, self._xmat = self.data.qpos, self.data.xpos, self.data.xmat
        self._xaxis, self._xanchor = self.data.xaxis, self.data.xanchor
        self._hinge_moves = (self.anc & self.hinge).astype(np.float64)  # (nbody, n)
        self._slide_moves = (self.anc & ~self.hinge).astype(np.float64)
        self._any_slide = bool((~self.hinge).any())
        self._key: bytes | None = None  # the pose last set (its bytes)
        self.q = np.zeros(self.n)  # and the pose itself
        self._points: np.ndarray | None = None

    def body_id(self, name: str, where: str) -> int:
        bid = self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise RetargetError(f"{where}: {name!r} is not a body of {self.mjcf.name}")
        return int(bid)

    def lever_bounds(self, points: np.ndarray) -> np.ndarray | None:
        """(len(points), n) ``rho[p, i]``: an upper bound, valid in every configuration, on how far
        mapping point ``p`` moves per radian of solved hinge ``i`` (its distance to the joint's anchor
        bounded by the chain: the point's offset, the body offsets and twice every joint anchor offset
        between them). So ``|dp| <= rho @ |dq|`` for any change of the solved joints. None where a
        joint other than a hinge sits on the way (a slide's travel is not bounded by an offset)."""
        m = self.model
        rho = np.zeros((len(points), self.n))
        jbody = m.jnt_bodyid[self.jids]
        for r, p in enumerate(points):
            b = int(self.point_body[p])
            for i in range(self.n):
                if not self.anc[b, i]:
                    continue
                a = int(jbody[i])
                total = float(np.linalg.norm(self.point_local[p]))
                total += float(np.linalg.norm(m.jnt_pos[self.jids[i]]))
                c = b
                while True:
                    for j in range(int(m.body_jntadr[c]), int(m.body_jntadr[c]) + int(m.body_jntnum[c])):
                        if int(m.jnt_type[j]) != _MOVING_JOINTS[0]:
                            return None
                        total += 2.0 * float(np.linalg.norm(m.jnt_pos[j]))
                    if c == a:
                        break
                    total += float(np.linalg.norm(m.body_pos[c]))
                    c = int(m.body_parentid[c])
                rho[r, i] = total
        return rho

    def set(self, q: np.ndarray) -> None:
        """Put the solved joints at ``q`` (rad), everything else at the model's qpos0, and run FK.

        Setting the pose already set is free (the solver, the limiter's checks and the report often
        evaluate one pose twice)."""
        key = np.asarray(q, dtype=np.float64).tobytes()
        if key == self._key:
            return
        # Only the solved joints' entries are ever written; every other stays at qpos0 from __init__.
        self._qpos[self.qadr] = q
        self._mj.mj_kinematics(self.model, self.data)
        self._key = key
        self.q = np.array(q, dtype=np.float64)
        self._points = None

    def points(self) -> np.ndarray:
        """(k, 3) world positions of every mapping point at the current configuration (cached per pose:
        treat as read-only)."""
        if self._points is None:
            R = self._xmat[self.point_body].reshape(-1, 3, 3)
            self._points = self._xpos[self.point_body] + (R @ self._local_col)[:, :, 0]
        return self._points

    def rot(self, body: int) -> np.ndarray:
        return self._xmat[body].reshape(3, 3).copy()

    def rots(self, bodies: np.ndarray) -> np.ndarray:
        return self._xmat[bodies].reshape(-1, 3, 3)

    def jac_points(self, P: np.ndarray, which: np.ndarray) -> np.ndarray:
        """(len(which), 3, n) translational Jacobians of the mapping points ``which`` at world positions
        ``P[which]``: per solved joint that moves the point's body, ``axis x (p - anchor)`` for a hinge,
        the axis for a slide, from MuJoCo's joint axes and anchors after ``mj_kinematics`` (what
        ``mj_jac`` gives for those columns, without ``mj_comPos`` and a call per point)."""
        ax, an = self._xaxis[self.jids], self._xanchor[self.jids]  # (n, 3) world
        r = P[which][:, None, :] - an  # (k, n, 3)
        hm = self._hinge_moves[self.point_body[which]]  # (k, n)
        J = np.empty((len(which), 3, self.n))
        J[:, 0] = (ax[:, 1] * r[..., 2] - ax[:, 2] * r[..., 1]) * hm
        J[:, 1] = (ax[:, 2] * r[..., 0] - ax[:, 0] * r[..., 2]) * hm
        J[:, 2] = (ax[:, 0] * r[..., 1] - ax[:, 1] * r[..., 0]) * hm
        if self._any_slide:
            J += ax.T[None] * self._slide_moves[self.point_body[which]][:, None, :]
        return J

    def jac_rots(self, bodies: np.ndarray) -> np.ndarray:
        """(k, 3, n) rotational Jacobians (world angular velocity) of ``bodies``."""
        axis = self._xaxis[self.jids] * self.hinge[:, None]  # (n, 3)
        return (axis[None, :, :] * self.anc[bodies][:, :, None]).transpose(0, 2, 1)


@dataclass
class _Vectors:
    """Reach and direction terms, vectorised: rows 3k..3k+2 of the residual for term k."""

    rows: np.ndarray  # (k,) term positions in the stacked residual
    a: np.ndarray
    b: np.ndarray
    frame: np.ndarray  # (k,) frame body per term
    sqrt_w: np.ndarray
    length: np.ndarray
    is_reach: np.ndarray
    moving_frame: bool
    any_direction: bool

    def __post_init__(self) -> None:
        # the points whose Jacobians the terms need, and where a and b sit in that list
        self.jac_points = np.unique(np.concatenate([self.a, self.b])).astype(np.int64)
        self.a_pos = np.searchsorted(self.jac_points, self.a)
        self.b_pos = np.searchsorted(self.jac_points, self.b)
        self.inv_length = 1.0 / np.maximum(self.length, 1e-12)
        self.direction_rows = np.nonzero(~self.is_reach)[0]
        same = bool(len(self.frame)) and bool((self.frame == self.frame[0]).all())
        self.single_frame = same and not self.moving_frame
        # the terms' rows as a slice when they are consecutive (views instead of fancy-index copies)
        k = len(self.rows)
        consecutive = k and bool((self.rows == np.arange(self.rows[0], self.rows[0] + k)).all())
        self.sel = slice(int(self.rows[0]), int(self.rows[0]) + k) if consecutive else self.rows
        d, kd = self.direction_rows, len(self.direction_rows)
        consecutive = kd and bool((d == np.arange(d[0], d[0] + kd)).all())
        self.direction_sel = slice(int(d[0]), int(d[0]) + kd) if consecutive else d


@dataclass
class _Orientation:
    row: int
    body: int
    frame: int
    sqrt_w: float
    zero_rel: np.ndarray
    body_mask: np.ndarray  # (n, 1): hinges that turn the body
    frame_mask: np.ndarray | None  # (n, 1): hinges that turn the frame (None: the frame is fixed)


@dataclass
class _Contacts:
    """One-sided penalties against self-collision: points outside boxes, point pairs apart."""

    points: np.ndarray  # (k,) point indices kept out of the boxes
    lo: np.ndarray  # (B, 3) box corners in frame-body coordinates
    hi: np.ndarray
    margin: float
    sqrt_w: float
    pair_a: np.ndarray  # (p,) point indices
    pair_b: np.ndarray
    distance: float
    pair_sqrt_w: float

    rho: np.ndarray | None = None  # (k, n) lever bounds of ``points`` (``RobotKinematics.lever_bounds``)
    rho_all: np.ndarray | None = None  # (k + p, n): ``rho`` rows, then the pairs' (rho_a + rho_b) rows

    def __post_init__(self) -> None:
        self.centre = (self.lo + self.hi) * 0.5
        self.half = (self.hi - self.lo) * 0.5


class Solver:
    """Damped least-squares IK with box bounds, warm-started from the previous frame."""

    def __init__(self, kin: RobotKinematics, mapping: RetargetMapping, lower: np.ndarray, upper: np.ndarray,
                 rest: np.ndarray):
        self.kin = kin
        self.mapping = mapping
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.rest = np.clip(np.asarray(rest, dtype=np.float64), self.lower, self.upper)
        where = f"{mapping.source}: retarget"
        kin.set(np.zeros(kin.n))
        P0 = kin.points()
        self.robot_lengths: dict[str, float] = {}
        vec_rows, a, b, fr, sw, ln, reach = [], [], [], [], [], [], []
        self.orient: list[_Orientation] = []
        for k, t in enumerate(mapping.terms):
            frame = kin.frame_body
            if t.robot_frame:
                frame = kin.body_id(t.robot_frame, f"{where}.terms.{t.name}.frame")
            if t.kind == "orientation":
                body = kin.body_id(t.robot_body, f"{where}.terms.{t.name}.robot")
                zero_rel = kin.rot(frame).T @ kin.rot(body)
                bm = (kin.anc[body] & kin.hinge)[:, None].astype(np.float64)
                fm = (kin.anc[frame] & kin.hinge)[:, None].astype(np.float64)
                self.orient.append(_Orientation(k, body, frame, float(np.sqrt(t.weight)), zero_rel, bm,
                                                fm if fm.any() else None))
                self.robot_lengths[t.name] = 1.0
                continue
            idx = [kin.point_index[p] for p in t.chain]
            length = float(np.linalg.norm(np.diff(P0[idx], axis=0), axis=1).sum())
            if length < 1e-6:
                raise RetargetError(
                    f"{where}.terms.{t.name}: robot points {t.chain} coincide at the zero pose"
                )
            self.robot_lengths[t.name] = length
            vec_rows.append(k)
            a.append(idx[0])
            b.append(idx[-1])
            fr.append(frame)
            sw.append(np.sqrt(t.weight))
            ln.append(length)
            reach.append(t.kind == "reach")
        fr_arr = np.array(fr, dtype=np.int64)
        self.vec = _Vectors(np.array(vec_rows, dtype=np.int64), np.array(a, dtype=np.int64),
                            np.array(b, dtype=np.int64), fr_arr, np.array(sw), np.array(ln),
                            np.array(reach, dtype=bool), bool(len(fr) and kin.anc[fr_arr].any()),
                            not all(reach))
        self.n_terms = len(mapping.terms)
        self.m = 3 * self.n_terms
        self._diag = np.arange(kin.n) * (kin.n + 1)
        self.contacts: _Contacts | None = None
        self._clear_at = None
        self._clear_slack = np.zeros(0)

    def set_contacts(self, boxes: np.ndarray | None) -> None:
        """Switch on the mapping's ``keep_out`` (``boxes`` (B, 2, 3): corners in frame coordinates) and
        ``apart`` penalties."""
        mp, kin = self.mapping, self.kin
        ko, ap = mp.keep_out, mp.apart
        if ko is None and ap is None:
            return
        empty = np.zeros(0, dtype=np.int64)
        pts = np.array([kin.point_index[p] for p in ko["points"]], dtype=np.int64) if ko else empty
        b = np.zeros((0, 2, 3)) if boxes is None else np.asarray(boxes, dtype=np.float64)
        pa = np.array([kin.point_index[a] for a, _ in ap["pairs"]], dtype=np.int64) if ap else empty
        pb = np.array([kin.point_index[c] for _, c in ap["pairs"]], dtype=np.int64) if ap else empty
        self.contacts = _Contacts(pts, b[:, 0], b[:, 1], ko["margin"] if ko else 0.0,
                                  float(np.sqrt(ko["weight"])) if ko else 0.0, pa, pb,
                                  ap["distance"] if ap else 0.0, float(np.sqrt(ap["weight"])) if ap else 0.0,
                                  None)
        rho = kin.lever_bounds(pts)
        # A point's frame coordinates move only through joints that do not also carry the frame
        # (those move both rigidly), so its lever bounds hold in the frame only if every joint that
        # moves the frame body moves the point too.
        frame_moves = kin.anc[kin.frame_body]
        if rho is not None and (frame_moves & ~kin.anc[kin.point_body[pts]]).any():
            rho = None
        rho_a, rho_b = kin.lever_bounds(pa), kin.lever_bounds(pb)
        self.contacts.rho = rho
        if rho is not None and rho_a is not None and rho_b is not None:
            self.contacts.rho_all = np.vstack([rho, rho_a + rho_b])
        self._clear_at: np.ndarray | None = None  # pose of the last evaluation that found no rows
        self._clear_slack = np.zeros(0)  # per point and pair: how far it was clear of its threshold

    def _contact_rows(self, P: np.ndarray, with_jac: bool):
        """Residuals and Jacobian rows of the self-collision penalties that are active (penetrating
        the margin); none at all when the arms are clear, which is most frames."""
        c, kin = self.contacts, self.kin
        if self._clear_at is not None:
            # Broad phase from the last clear evaluation: no point can have moved more than its lever
            # bounds times the joint change, so one clear of every threshold by more than that (and a
            # rounding slack) still is: no rows, exactly as the full test would find.
            if (self._clear_slack - c.rho_all @ np.abs(kin.q - self._clear_at)).min() > 1e-9:
                return None, None
            self._clear_at = None
        res, jac = [], []
        slack_box = slack_pair = None
        if len(c.points) and len(c.lo):
            Rf = kin.data.xmat[kin.frame_body].reshape(3, 3)
            Pf = (P[c.points] - kin.data.xpos[kin.frame_body]) @ Rf  # (k, 3) frame coordinates
            d = Pf[:, None, :] - c.centre[None]  # (k, B, 3)
            qd = np.abs(d) - c.half
            qmax = qd.max(-1)
            # Broad phase: the distance to a box is at least the largest per-axis excess, so a point
            # clear of every box on some axis by the margin (+ rounding slack) cannot be a hit.
            hit_k = ()
            if qmax.min() < c.margin + 1e-9:
                outside = np.maximum(qd, 0.0)
                out_norm = np.sqrt((outside * outside).sum(-1))
                sdf = out_norm + np.minimum(qmax, 0.0)  # signed distance to each box
                hit_k, hit_b = np.nonzero(sdf < c.margin)
                slack_box = sdf.min(1) - c.margin
            else:
                slack_box = qmax.min(1) - c.margin  # qmax <= sdf
            if len(hit_k):
                res.append(c.sqrt_w * (c.margin - sdf[hit_k, hit_b]))
                if with_jac:
                    dh, qh, on = d[hit_k, hit_b], qd[hit_k, hit_b], out_norm[hit_k, hit_b]
                    sign = np.where(dh >= 0, 1.0, -1.0)
                    grad_out = sign * np.maximum(qh, 0.0) / np.maximum(on, 1e-12)[:, None]
                    grad_in = sign * (qh == qh.max(-1, keepdims=True))
                    normal = np.where((on > 0)[:, None], grad_out, grad_in)  # outward, frame coords
                    Jf = Rf.T @ kin.jac_points(P, c.points[hit_k])  # (h, 3, n)
                    jac.append(-c.sqrt_w * (normal[:, None, :] @ Jf)[:, 0, :])
        if len(c.pair_a):
            v = P[c.pair_a] - P[c.pair_b]
            d2 = (v * v).sum(1)
            dist = np.sqrt(d2)
            slack_pair = dist - c.distance
            hit = ()
            if math.sqrt(d2.min()) < c.distance:  # sqrt is monotone: the closest pair decides
                hit = np.nonzero(dist < c.distance)[0]
            if len(hit):
                res.append(c.pair_sqrt_w * (c.distance - dist[hit]))
                if with_jac:
                    u = v[hit] / np.maximum(dist[hit], 1e-12)[:, None]
                    dJ = kin.jac_points(P, c.pair_a[hit]) - kin.jac_points(P, c.pair_b[hit])
                    jac.append(-c.pair_sqrt_w * (u[:, None, :] @ dJ)[:, 0, :])
        if not res:
            if c.rho_all is not None:
                self._clear_at = kin.q.copy()
                self._clear_slack = np.concatenate([
                    slack_box if slack_box is not None else np.full(len(c.points), np.inf),
                    slack_pair if slack_pair is not None else np.zeros(0)])
            return None, None
        return np.concatenate(res), (np.concatenate(jac) if with_jac else None)

    def pairs_clear(self, P: np.ndarray) -> bool:
        """Whether every ``apart`` pair is at least its distance apart at points ``P`` (the pair test
        of ``_contact_rows``)."""
        c = self.contacts
        if not len(c.pair_a):
            return True
        v = P[c.pair_a] - P[c.pair_b]
        return not math.sqrt((v * v).sum(1).min()) < c.distance

    def contact_penalty(self, q: np.ndarray) -> float:
        """Largest self-collision penalty residual at ``q`` (0: clear), without the matching terms."""
        if self.contacts is None:
            return 0.0
        self.kin.set(q)
        rc, _ = self._contact_rows(self.kin.points(), False)
        return 0.0 if rc is None else float(rc.max())

    # ------------------------------------------------------------------ residuals
    def residuals(self, q: np.ndarray, targets: np.ndarray, with_jac: bool = True, contacts: bool = True):
        """Stacked weighted residuals (m,) and Jacobian (m, n) at ``q``: three rows per term, then the
        active self-collision rows (their number varies).

        ``targets`` is (n_terms, 3, 3): ``[k, 0]`` the target vector of a reach/direction term, ``[k]``
        the target rotation (frame coordinates) of an orientation term.
        """
        kin = self.kin
        kin.set(q)
        n = kin.n
        r = np.empty((self.n_terms, 3))
        J = np.empty((self.n_terms, 3, n)) if with_jac else None
        vec = self.vec
        P = None
        if len(vec.rows):
            P = kin.points()
            V = P[vec.b] - P[vec.a]  # (k, 3) world
            if vec.single_frame:
                Rf = kin._xmat[vec.frame[0]].reshape(3, 3)
                W = V @ Rf  # rows: Rf^T v, frame coordinates
            else:
                RfT = kin.rots(vec.frame).transpose(0, 2, 1)  # (k, 3, 3)
                W = (RfT @ V[:, :, None])[:, :, 0]
            norm = np.maximum(np.sqrt((W * W).sum(1)), 1e-9)
            scale = np.where(vec.is_reach, vec.inv_length, 1.0 / norm)  # reach: /L, direction: unit
            U = W * scale[:, None]
            r[vec.sel] = vec.sqrt_w[:, None] * (U - targets[vec.sel, 0])
            if with_jac:
                JT = kin.jac_points(P, vec.jac_points)
                dV = JT[vec.b_pos] - JT[vec.a_pos]  # (k, 3, n)
                if vec.moving_frame:
                    Jf = kin.jac_rots(vec.frame)
                    dV = dV + np.cross(V[:, :, None], Jf, axis=1)  # d(Rf^T v) = Rf^T (dv + [v]x dw_f)
                dW = Rf.T @ dV if vec.single_frame else RfT @ dV
                if vec.any_direction:
                    # unit vector: (I - u u^T) dW / |w|, only for direction rows
                    dirn = vec.direction_sel
                    u = W[dirn] / norm[dirn][:, None]
                    dWd = dW[dirn]
                    dW[dirn] = dWd - u[:, :, None] * (u[:, None, :] @ dWd)
                J[vec.sel] = (vec.sqrt_w * scale)[:, None, None] * dW
        xmat = kin._xmat
        for o in self.orient:
            Rf = xmat[o.frame].reshape(3, 3)
            r[o.row] = o.sqrt_w * log_so3(Rf.T @ xmat[o.body].reshape(3, 3) @ targets[o.row].T)
            if with_jac:
                axis = kin._xaxis[kin.jids]  # (n, 3) world joint axes
                Jw = (axis * o.body_mask).T  # rows x, y, z; columns the solved joints
                if o.frame_mask is not None:
                    Jw = Jw - (axis * o.frame_mask).T
                J[o.row] = o.sqrt_w * (Rf.T @ Jw)
        if contacts and self.contacts is not None:
            if P is None:
                P = kin.points()
            rc, Jc = self._contact_rows(P, with_jac)
            if rc is not None:
                r_all = np.concatenate([r.reshape(-1), rc])
                return r_all, (np.concatenate([J.reshape(3 * self.n_terms, n), Jc]) if with_jac else None)
        if with_jac:
            return r.reshape(-1), J.reshape(3 * self.n_terms, n)
        return r.reshape(-1), None

    # ------------------------------------------------------------------ solve
    def solve(self, targets: np.ndarray, q_start: np.ndarray, lower: np.ndarray | None = None,
              upper: np.ndarray | None = None, q_ref: np.ndarray | None = None, iterations: int | None = None,
              tol: float = 1e-5, continuity: bool = True) -> np.ndarray:
        """One frame: the bounded least-squares optimum near ``q_start``.

        ``q_ref`` (default ``q_start``) is what the continuity term pulls towards; ``lower``/``upper``
        (default the joint limits) are hard bounds, e.g. the box a velocity/acceleration limiter allows.
        ``continuity=False`` drops the continuity term (the first frame has no previous one).
        """
        mp = self.mapping
        iters = iterations or mp.iterations
        wp, wc = mp.posture_weight, (mp.continuity_weight if continuity else 0.0)
        lo = self.lower if lower is None else lower
        hi = self.upper if upper is None else upper
        q = _clip(q_start, lo, hi)
        ref = q if q_ref is None else q_ref
        reg = wp + wc + mp.damping
        diag = self._diag
        lo_in, hi_in = lo + 1e-12, hi - 1e-12
        check_contacts = True
        for _ in range(iters):
            r, J = self.residuals(q, targets, contacts=check_contacts)
            g = J.T @ r + wp * (q - self.rest) + wc * (q - ref)
            H = J.T @ J
            H.flat[diag] += reg
            step = -_spd_solve(H, g)
            # Active set on the bounds: joints at a bound whose step points outward are held there.
            at_lo, at_hi = q <= lo_in, q >= hi_in
            blocked = None
            if at_lo.any() or at_hi.any():
                blocked = (at_lo & (step < 0)) | (at_hi & (step > 0))
            if blocked is not None and blocked.any():
                free = ~blocked
                step = np.zeros_like(step)
                if free.any():
                    step[free] = -_spd_solve(H[free][:, free], g[free])
            q_new = _clip(q + step, lo, hi)
            if len(r) > 3 * self.n_terms:
                # Self-collision rows are active: they switch on and off along the step, so accept it
                # only if it lowers the objective, else halve it (a few times at most).
                def cost(x, rr):
                    return rr @ rr + wp * np.sum((x - self.rest) ** 2) + wc * np.sum((x - ref) ** 2)

                c0 = cost(q, r)
                for _ in range(BACKTRACKS):
                    r_new, _ = self.residuals(q_new, targets, with_jac=False)
                    if cost(q_new, r_new) <= c0:
                        break
                    step = 0.5 * step
                    q_new = _clip(q + step, lo, hi)
                else:
                    q_new = q  # no descent along this step: stay
            moved = float(np.abs(q_new - q).max())
            q = q_new
            if moved < tol:
                break
            # Clear of the body and only a small step taken: the next steps need not look again.
            if len(r) == 3 * self.n_terms and moved < SMALL_STEP:
                check_contacts = False
        return q
