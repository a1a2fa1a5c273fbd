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
        + w_collision sum_pairs max(0, margin_p - d_p(q))^2,
    lower <= q <= upper

``d_p``: the distance between the two collision geoms of pair ``p`` of the MJCF (``retarget.collision``,
the same geoms and margins the whole-trajectory plan keeps as hard constraints and validation collides).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)
from retarget.errors import RetargetError
from retarget.mapping import RetargetMapping

if TYPE_CHECKING:  # collision imports the batched residuals, which import this module
    from retarget.collision import SelfCollision


def _clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``np.clip`` without its dispatch overhead (hot path, a few microseconds per call)."""
    return np.minimum(np.maximum(x, lo), hi)


def held_at_bounds(q: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """The bounds' active set of a Newton step: the joints of ``q`` at a bound (to 1e-12) whose ``step``
    points outward, held there (the step is solved again without them); None where there are none.
    Elementwise, so one pose or a whole clip (``retarget.clip_ik``: the same rule on the banded system)."""
    at_lo, at_hi = q <= lo + 1e-12, q >= hi - 1e-12
    if not (at_lo.any() or at_hi.any()):
        return None
    held = (at_lo & (step < 0)) | (at_hi & (step > 0))
    return held if held.any() else None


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
#: Geom pairs within this distance (m) of their margin are measured exactly at a pose clear of contact;
#: the rest are known to be at least this far outside it (the broad phase's lever bounds start there).
BROAD = 0.05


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

    def lever_bounds(self, bodies: np.ndarray, offsets: np.ndarray) -> np.ndarray | None:
        """(len(bodies), n) ``rho[p, i]``: an upper bound, valid in every configuration, on how far any
        point within ``offsets[p]`` (m) of body ``bodies[p]``'s origin moves per radian of solved hinge
        ``i`` (its distance to the joint's anchor bounded by the chain: the offset, the body offsets and
        twice every joint anchor offset between them). So ``|dp| <= rho @ |dq|`` for any change of the
        solved joints. None where a joint other than a hinge sits on the way (a slide's travel is not
        bounded by an offset)."""
        m = self.model
        rho = np.zeros((len(bodies), self.n))
        jbody = m.jnt_bodyid[self.jids]
        for r, (b, offset) in enumerate(zip(np.asarray(bodies).tolist(), offsets, strict=True)):
            for i in range(self.n):
                if not self.anc[b, i]:
                    continue
                a = int(jbody[i])
                total = float(offset)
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

    def pair_lever_bounds(self, collision: SelfCollision) -> np.ndarray | None:
        """(n_pairs, n): how fast, per radian of each solved hinge, the distance between the two geoms
        of each pair of ``collision`` can change at most (both geoms' points bounded by their centre's
        offset plus their bounding radius; distances are 1-Lipschitz in each point). None as for
        ``lever_bounds``. The kinematics model has the same bodies as ``collision``'s (only geoms
        removed)."""
        m = collision.model
        per_geom = []
        for g in (collision.g1, collision.g2):
            offset = np.linalg.norm(m.geom_pos[g], axis=1) + m.geom_rbound[g]
            per_geom.append(self.lever_bounds(m.geom_bodyid[g], offset))
        if per_geom[0] is None or per_geom[1] is None:
            return None
        return per_geom[0] + per_geom[1]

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
    """The self-collision penalty: every geom pair of ``collision`` closer than its margin."""

    collision: SelfCollision
    sqrt_w: float
    rho: np.ndarray | None  # (n_pairs, n) lever bounds of the pair distances (``pair_lever_bounds``)

    def rows(self, near) -> tuple[np.ndarray, np.ndarray]:
        """The penalty's residuals and Jacobian rows for pairs inside their margin (a ``Proximity``):
        ``sqrt_w (margin - d)`` and its gradient ``-sqrt_w grad d``."""
        return self.sqrt_w * (near.margin - near.distance), -self.sqrt_w * near.grad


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

    def set_collision(self, collision: SelfCollision | None, weight: float) -> None:
        """Switch on the clearance penalty (``weight`` per square metre) between ``collision``'s geom
        pairs; None or weight 0 switch it off."""
        if collision is None or weight <= 0.0 or not collision.n_pairs:
            self.contacts = None
            return
        self.contacts = _Contacts(collision, float(np.sqrt(weight)), self.kin.pair_lever_bounds(collision))
        self._clear_at: np.ndarray | None = None  # pose of the last evaluation that found no rows
        self._clear_slack = np.zeros(0)  # per pair: how far it was clear of its margin there

    def _contact_rows(self, with_jac: bool):
        """Residuals and Jacobian rows of the clearance penalty for the pairs inside their margin at the
        pose set last (``kin.q``); none at all when the arms are clear, which is most frames."""
        c, q = self.contacts, self.kin.q
        if self._clear_at is not None:
            # Broad phase from the last clear evaluation: no pair's distance can have changed by more
            # than its lever bounds times the joint change, so one clear of its margin by more than that
            # (and a rounding slack) still is: no rows, exactly as the full test would find.
            if (self._clear_slack - c.rho @ np.abs(q - self._clear_at)).min() > 1e-9:
                return None, None
            self._clear_at = None
        near = c.collision.near(q, BROAD, with_grad=False)
        inside = near.distance < near.margin
        if not inside.any():
            if c.rho is not None:
                slack = np.full(c.collision.n_pairs, BROAD)
                slack[near.pair] = near.distance - near.margin
                self._clear_at, self._clear_slack = q.copy(), slack
            return None, None
        if not with_jac:
            return c.sqrt_w * (near.margin - near.distance)[inside], None
        return c.rows(c.collision.near(q, 0.0))  # the same pairs, with gradients

    def contact_penalty(self, q: np.ndarray) -> float:
        """Largest self-collision penalty residual at ``q`` (0: clear), without the matching terms."""
        if self.contacts is None:
            return 0.0
        self.kin.set(q)
        rc, _ = self._contact_rows(False)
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
            rc, Jc = self._contact_rows(with_jac)
            if rc is not None:
                r_all = np.concatenate([r.reshape(-1), rc])
                return r_all, (np.concatenate([J.reshape(3 * self.n_terms, n), Jc]) if with_jac else None)
        if with_jac:
            return r.reshape(-1), J.reshape(3 * self.n_terms, n)
        return r.reshape(-1), None

    # ------------------------------------------------------------------ solve
    def solve(self, targets: np.ndarray, q_start: np.ndarray, lower: np.ndarray | None = None,
              upper: np.ndarray | None = None, q_ref: np.ndarray | None = None, iterations: int | None = None,
              tol: float = 1e-5, continuity: bool = True, contacts: bool = True) -> np.ndarray:
        """One frame: the bounded least-squares optimum near ``q_start``.

        ``q_ref`` (default ``q_start``) is what the continuity term pulls towards; ``lower``/``upper``
        (default the joint limits) are hard bounds, e.g. the box a velocity/acceleration limiter allows.
        ``continuity=False`` drops the continuity term (the first frame has no previous one);
        ``contacts=False`` the clearance penalty (the plan's start, ``retarget.clip_ik``).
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
        for _ in range(iters):
            r, J = self.residuals(q, targets, contacts=contacts)
            g = J.T @ r + wp * (q - self.rest) + wc * (q - ref)
            H = J.T @ J
            H.flat[diag] += reg
            step = -_spd_solve(H, g)
            blocked = held_at_bounds(q, step, lo, hi)
            if blocked is not None:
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
        return q
