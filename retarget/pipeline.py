"""The retargeting pipeline, one frame at a time so offline and online runs are the same code.

Per frame: human targets (``targets``) -> inverse kinematics within the joint limits, warm-started
from the previous frame (``solver``) -> optional smoothing (``smoothing``) -> hard velocity,
acceleration and braking-aware position limits (``limits``). Joints the mapping does not move are
held at the robot's standing pose (or rest). Offline, the IK runs over the whole clip first
(``clip_ik``) so that smoothing can be zero-phase, and the whole trajectory is then optimised under
the limits and self-collision (``optimise_targets``); the causal limiter runs on the result as a last
guard and changes nothing. ``retarget_targets`` is the causal path (online without look-ahead).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from retarget.balance import plan_balanced
from retarget.clip_ik import ClipIK
from retarget.collision import SelfCollision
from retarget.errors import RetargetError
from retarget.limits import Limiter, apply_limits
from retarget.mapping import RetargetMapping, SkeletonMap, parse_mapping
from retarget.optimise import OptimiseInfo, OptimiseSettings, TrajectoryOptimiser
from retarget.smoothing import CausalSmoother, zero_phase
from retarget.solver import RobotKinematics, Solver
from retarget.targets import HumanSide, human_targets, prepare_human

#: Iterations and step tolerance for the very first frame (solved from the rest pose, not warm-started):
#: it is converged fully, so a still human gives a still robot from the first frame on.
FIRST_FRAME_ITERATIONS = 300
FIRST_FRAME_TOL = 1e-12
#: LM steps inside the limiter's box for a frame whose limited step would collide.
CONTACT_ITERATIONS = 4
#: A stopping path may enter each geom pair's clearance margin by this share of it (the IK's own soft
#: penalty lets poses sit a little inside the margin; the geoms touch only beyond all of it).
BRAKE_TOLERANCE = 0.5
#: Geom pairs within this distance (m) of their margin are measured exactly for the stopping-path check;
#: the rest are known to be at least this far outside it (lever bounds take it from there).
BRAKE_REACH = 0.05
#: A joint the optimisation moved this far (rad) off its per-frame IK path counts as "limits active".
ACTIVE_TOL = 1e-4


def check_motion(motion, source: str) -> None:
    """Zero-length and non-finite motions are refused, naming the first bad frame and joint."""
    if motion.n_frames == 0:
        raise RetargetError(f"{source}: motion has zero frames; nothing to retarget")
    names = motion.skeleton.names
    arrays = (("rotation", motion.rotations), ("translation", getattr(motion, "translations", None)))
    for label, arr in arrays:
        if arr is None:
            continue
        bad = ~np.isfinite(arr)
        if bad.any():
            frame, joint = np.argwhere(bad.reshape(arr.shape[0], arr.shape[1], -1).any(axis=2))[0]
            raise RetargetError(f"{source}: frame {frame}: joint {names[joint]!r} has a non-finite {label}")
    bad = ~np.isfinite(motion.root_translation)
    if bad.any():
        frame = int(np.argwhere(bad.any(axis=1))[0][0])
        raise RetargetError(f"{source}: frame {frame}: root translation is not finite")


@dataclass
class Prepared:
    """Everything fixed for one robot + skeleton: mapping, kinematics, solver, limits, held joints."""

    spec: object
    mapping: RetargetMapping
    skmap: SkeletonMap
    solver: Solver
    human: HumanSide
    solved: np.ndarray  # (n_solved,) indices of solved joints in the robot's joint order
    hold: np.ndarray  # (n,) value for every joint (held joints keep it)
    lower: np.ndarray  # (n,) limits used: the servo limits, narrowed by joint_margin_deg and bounds
    upper: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    notes: list[str] = field(default_factory=list)
    _collision: SelfCollision | None = field(default=None, repr=False)

    @property
    def names(self) -> list[str]:
        return list(self.spec.joint_names)

    def self_collision(self) -> SelfCollision:
        """The MJCF's collision geoms with the mapping's margins, held joints at the hold pose (built
        once, on first use: the IK's clearance penalty, the stopping-path check and the plan share it)."""
        if self._collision is None:
            where = self.spec.path.name if getattr(self.spec, "path", None) else self.spec.name
            c = self.mapping.collision
            self._collision = SelfCollision(self.spec.mjcf, list(self.mapping.joints),
                                            dict(zip(self.names, self.hold, strict=True)), c.by_pair(),
                                            c.margin, f"{where}: retarget")
        return self._collision


def robot_mapping(spec, profile: str | None = None, amplitude: float | None = None) -> RetargetMapping:
    """The robot's checked ``retarget:`` section with ``profile``'s playback settings and a command-line
    ``amplitude`` on top; every error names the YAML key path (``RetargetError``, exit 2)."""
    where = spec.path.name if getattr(spec, "path", None) else spec.name
    mapping = parse_mapping(spec.retarget, where, list(spec.joint_names), profile).with_overrides(amplitude)
    retarget_limits(spec, mapping)  # a margin that leaves a joint no range fails here, before any motion
    return mapping


def retarget_limits(spec, mapping: RetargetMapping) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) rad the retargeter keeps to: each solved joint's servo limits moved
    ``joint_margin_deg`` inwards, then cut to ``bounds`` (a bound is a branch choice, not a servo limit,
    so it is not moved). Held joints keep their limits (the margin is for joints the motion drives)."""
    where = spec.path.name if getattr(spec, "path", None) else spec.name
    names = list(spec.joint_names)
    lower, upper = spec.lower.copy(), spec.upper.copy()
    m = mapping.joint_margin
    for j in mapping.joints:
        i = names.index(j)
        if m > 0.0:
            if lower[i] + m >= upper[i] - m:
                raise RetargetError(
                    f"{where}: {mapping.keys['joint_margin_deg']}: "
                    f"{np.degrees(m):g} deg leaves {j} no range (limits [{np.degrees(lower[i]):g}, "
                    f"{np.degrees(upper[i]):g}] deg)")
            lower[i], upper[i] = lower[i] + m, upper[i] - m
    for j, (lo, hi) in mapping.bounds.items():
        i = names.index(j)
        lower[i], upper[i] = max(lower[i], lo), min(upper[i], hi)
        if lower[i] > upper[i]:
            what = " narrowed by joint_margin_deg" if m > 0.0 else ""
            raise RetargetError(f"{where}: retarget.bounds.{j} lies outside the joint's limits{what}")
    return lower, upper


def prepare(spec, skeleton, skeleton_map: str | None = None, source: str = "motion",
            profile: str | None = None, amplitude: float | None = None) -> Prepared:
    """Interpret ``spec.retarget`` (with ``profile`` and ``amplitude``, see ``robot_mapping``) against the
    robot's joints and MJCF and the motion's skeleton."""
    mapping = robot_mapping(spec, profile, amplitude)
    notes: list[str] = []
    skmap = SkeletonMap.load(skeleton_map or mapping.skeleton)
    if skeleton_map is None:
        skmap = _pick_skeleton(skmap, mapping, list(skeleton.names), source, notes)
    names = list(spec.joint_names)
    solved = np.array([names.index(j) for j in mapping.joints], dtype=np.int64)
    lower, upper = retarget_limits(spec, mapping)
    pose = spec.pose() if hasattr(spec, "pose") else {n: r for n, r in zip(names, spec.rest, strict=True)}
    hold = np.clip(np.array([pose.get(n, 0.0) for n in names], dtype=np.float64), lower, upper)
    kin = RobotKinematics(spec.mjcf, mapping)
    rest = np.clip(spec.rest[solved], lower[solved], upper[solved])
    solver = Solver(kin, mapping, lower[solved], upper[solved], rest)
    human = prepare_human(mapping, skmap, list(skeleton.names), skeleton.rest_positions(), solver, source)
    prep = Prepared(spec, mapping, skmap, solver, human, solved, hold, lower, upper,
                    spec.max_velocity.copy(), spec.max_acceleration.copy(), notes)
    if mapping.collision.weight > 0.0:
        solver.set_collision(prep.self_collision(), mapping.collision.weight)
    return prep


def _pick_skeleton(default: SkeletonMap, mapping: RetargetMapping, joint_names: list[str], source: str,
                   notes: list[str]) -> SkeletonMap:
    """The robot's default skeleton file, or else the one shipped file that names every needed bone.

    Lets a ZEGGS-style BVH retarget without ``--skeleton``; when no file fits, the error is the
    default file's, naming the first missing bone.
    """
    needed = [*mapping.human_names(), "l_shoulder", "r_shoulder"]
    names = set(joint_names)

    def fits(sk: SkeletonMap) -> bool:
        return all(b in sk.bones and sk.bones[b] in names for b in needed) and sk.bones.get(sk.frame) in names

    if fits(default):
        return default
    from retarget.mapping import SKELETON_DIR

    matches = []
    for path in sorted(SKELETON_DIR.glob("*.yaml")):
        try:
            candidate = SkeletonMap.load(path)
        except RetargetError:  # another kind of skeleton file sharing the folder (e.g. the avatar's)
            continue
        if fits(candidate):
            matches.append(candidate)
    if len(matches) == 1:
        notes.append(f"{source}: skeleton has no {default.name} bones; using skeleton mapping "
                     f"{matches[0].path.name}")
        return matches[0]
    return default


class FrameStepper:
    """The causal per-frame core shared by offline and online retargeting."""

    def __init__(self, prep: Prepared, fps: float, smoothing_hz: float | None = None):
        self.prep = prep
        self.fps = float(fps)
        self.limiter = Limiter(prep.lower, prep.upper, prep.max_velocity, prep.max_acceleration, self.fps)
        self.smoother = CausalSmoother(smoothing_hz, self.fps, len(prep.solved)) if smoothing_hz else None
        self.q: np.ndarray | None = None  # last IK solution (solved joints)
        self._dist_key: bytes | None = None  # pose of the cached ``_distances``
        self._dist = np.zeros(0)
        c = prep.solver.contacts
        if c is not None:
            margin = c.collision.margin
            self._allowed = (1.0 - BRAKE_TOLERANCE) * margin  # (n_pairs,) what a stopping path must keep

    def ideal(self, targets: np.ndarray) -> np.ndarray:
        """IK for one frame's targets (n_terms, 3, 3), warm-started from the previous frame."""
        solver = self.prep.solver
        if self.q is None:
            self.q = solver.solve(targets, solver.rest, iterations=FIRST_FRAME_ITERATIONS,
                                  tol=FIRST_FRAME_TOL, continuity=False)
        else:
            self.q = solver.solve(targets, self.q)
        return self.q

    def full(self, q_solved: np.ndarray) -> np.ndarray:
        out = self.prep.hold.copy()
        out[self.prep.solved] = q_solved
        return out

    def limit(self, q_full: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """The limiter's step towards ``q_full``. Where that step would put an arm into the body (the
        joints lag the IK path differently), the solver re-solves inside the box the limiter admits, so
        the joints move around the obstacle; the hard limits hold either way."""
        lim = self.limiter
        want, lo, hi = lim.plan(q_full)
        solver = self.prep.solver
        s = self.prep.solved
        # Only where the limiter changed the IK solution (which already kept out of the body) can the
        # limited pose collide.
        if (solver.contacts is not None and lim.y is not None
                and np.abs(want[s] - q_full[s]).max() > 1e-9):
            if self._collides(want[s]):
                want = want.copy()
                want[s] = solver.solve(targets, want[s], lo[s], hi[s], q_ref=want[s],
                                       iterations=CONTACT_ITERATIONS)
        if solver.contacts is not None and lim.y is not None:
            want = self._brake_clear(want)
        return lim.commit(want)

    def _intrusion(self, q_full: np.ndarray) -> float:
        """Deepest intrusion (m) of the pose and of its stopping path past what a stopping path must keep
        of each geom pair's clearance (``BRAKE_TOLERANCE``): a step whose stopping path runs an arm into
        the body commits it to a contact the limits cannot undo. <= 0: clear.

        Exact where it is > 0; a value <= 0 may be an upper bound instead: once the distances of the last
        evaluated pose minus the most the joints' travel can change them (lever bounds) prove a pose of
        the path clear, that pose is not evaluated."""
        c, s = self.prep.solver.contacts, self.prep.solved
        rho = c.rho
        slack0 = self._distances(q_full[s]) - self._allowed
        worst = -float(slack0.min())
        if rho is not None:
            # the whole stopping path at once, from its closed-form travel
            bound = -float((slack0 - rho @ self.limiter.braking_travel(q_full)[s]).min()) + 1e-9
            if bound <= 0.0:
                return max(worst, bound)
        path = self.limiter.stopping_path(q_full)
        if not len(path):
            return worst
        path = path[:, s]
        if rho is None:
            for q in path:
                worst = max(worst, -float((self._distances(q) - self._allowed).min()))
            return worst
        ref_q, ref = q_full[s], slack0
        for q in path:
            bound = -float((ref - rho @ np.abs(q - ref_q)).min()) + 1e-9
            if bound <= 0.0:
                worst = max(worst, bound)
                continue
            ref_q, ref = q, self._distances(q) - self._allowed
            worst = max(worst, -float(ref.min()))
        return worst

    def _collides(self, q: np.ndarray) -> bool:
        """``solver.contact_penalty(q) > 0`` (a geom pair inside its margin), sharing the distances with
        ``_intrusion`` of the same pose."""
        return bool((self._distances(q) < self.prep.solver.contacts.collision.margin).any())

    def _distances(self, q: np.ndarray) -> np.ndarray:
        """(n_pairs,) distance (m) of each geom pair at solved-joint pose ``q``, exact for the pairs
        within ``BRAKE_REACH`` of their margin, margin + ``BRAKE_REACH`` (a lower bound) for the rest. The
        last pose's is kept: the collision test and the stopping-path check of a frame ask for the same."""
        key = q.tobytes()
        if key == self._dist_key:
            return self._dist
        sc = self.prep.solver.contacts.collision
        near = sc.near(q, BRAKE_REACH, with_grad=False)
        dist = sc.margin + BRAKE_REACH
        dist[near.pair] = near.distance
        self._dist_key, self._dist = key, dist
        return dist

    def _brake_clear(self, want: np.ndarray) -> np.ndarray:
        """``want`` unless its stopping path intrudes into a geom pair's clearance by more than
        ``BRAKE_TOLERANCE`` x its margin; then the clear candidate closest to it: ``want`` with one solved
        joint braking hard (the arm keeps moving around the body, e.g. the elbow opens while the
        shoulder waits), half-way to hard braking, or hard braking of every joint; else the one that
        intrudes least. Every candidate takes each joint's value from ``want`` or from the braking
        step, both inside the limiter's per-joint box, so this never breaks a limit."""
        depth = self._intrusion(want)
        if depth <= 0.0:
            return want
        brake = self.limiter.braking_position()
        cands = []
        for j in self.prep.solved:
            if abs(want[j] - brake[j]) > 1e-12:
                cand = want.copy()
                cand[j] = brake[j]
                cands.append(cand)
        cands += [brake + 0.5 * (want - brake), brake]
        # The clear candidate nearest to ``want`` wins (the first listed among equals), so look at them
        # nearest first and stop at the first clear one; only when none is clear do all depths count.
        dists = [float(np.abs(cand - want).sum()) for cand in cands]
        depths = [np.inf] * len(cands)
        for i in sorted(range(len(cands)), key=dists.__getitem__):  # stable: listing order among equals
            depths[i] = self._intrusion(cands[i])  # a value <= 0 is only compared with 0
            if depths[i] <= 0.0:
                return cands[i]
        best, best_depth = want, depth
        for cand, d in zip(cands, depths, strict=True):
            if d < best_depth:  # none is clear: the one that intrudes least (the first among equals)
                best, best_depth = cand, d
        return best


def retarget_targets(prep: Prepared, targets: np.ndarray, fps: float, smoothing_hz: float | None = None,
                     online: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All frames: (ideal IK (T, n_solved), final positions (T, n), limiter-active (T, n) bool)."""
    T = targets.shape[0]
    st = FrameStepper(prep, fps, smoothing_hz if online else None)
    ideal = np.empty((T, len(prep.solved)))
    for t in range(T):
        ideal[t] = st.ideal(targets[t])
    smoothed = ideal
    if smoothing_hz and not online:
        smoothed = zero_phase(ideal, smoothing_hz, fps)
    elif st.smoother is not None:
        smoothed = st.smoother.step(ideal)
    out = np.empty((T, len(prep.names)))
    active = np.zeros(out.shape, dtype=bool)
    for t in range(T):
        out[t] = st.limit(st.full(smoothed[t]), targets[t])
        active[t] = st.limiter.active
    return ideal, out, active


def optimise_targets(prep: Prepared, targets: np.ndarray, fps: float, smoothing_hz: float | None = None,
                     settings: OptimiseSettings | None = None, guard: bool = True
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, OptimiseInfo]:
    """All frames, optimised as a whole: (ideal IK (T, n_solved), final (T, n), limiter-active (T, n),
    what the optimisation did). The ideal IK is the clip's (``retarget.clip_ik``: the per-frame objective
    over the whole clip at once). With smoothing, the optimisation tracks what the zero-phase smoothed
    IK path achieves (so the smoothing is kept) instead of the human targets. ``guard=False`` leaves out
    the causal limiter afterwards (only for measuring what a dropped constraint would have given)."""
    from retarget.report import achieved

    ideal = ClipIK(prep)(targets, FIRST_FRAME_ITERATIONS, FIRST_FRAME_TOL)
    start, goal = ideal, targets
    if smoothing_hz:
        start = zero_phase(ideal, smoothing_hz, fps)
        goal = achieved(prep.solver, start)
    opt = TrajectoryOptimiser(prep, fps, prep.self_collision(), settings)
    q, info = plan_balanced(opt, goal, start, lambda qs: _with_held(prep, qs), fps)
    out = _with_held(prep, q)
    final = out
    if guard:
        final, _ = apply_limits(out, prep.lower, prep.upper, prep.max_velocity, prep.max_acceleration, fps)
    info.limiter_change_rad = float(np.abs(final - out).max())
    # "limiter active" of the optimised path: where the constraints moved a joint off its IK path
    active = np.zeros(final.shape, dtype=bool)
    active[:, prep.solved] = np.abs(final[:, prep.solved] - start) > ACTIVE_TOL
    return ideal, final, active, info


def _with_held(prep: Prepared, q: np.ndarray) -> np.ndarray:
    """(T, n) every joint: the solved ones from ``q`` (T, n_solved), the rest at the hold pose."""
    out = np.repeat(prep.hold[None], len(q), axis=0)
    out[:, prep.solved] = q
    return out


def scale_motion(motion, amplitude: float):
    """The motion with every non-root joint's rotation scaled toward the rest pose (its exp-map times
    ``amplitude``; the root's turn and path stay). Why: a motion whose strokes are full human size drives
    a small robot's arms into their limits and into each other; a share of it stays inside."""
    if amplitude == 1.0:
        return motion
    out = motion.copy()
    out.rotations[:, 1:] *= amplitude
    return out


def motion_targets(prep: Prepared, motion) -> np.ndarray:
    """(T, n_terms, 3, 3) human targets of a motion (see ``targets.human_targets``), at the mapping's
    ``amplitude``: the one place both the offline and the online path scale the motion."""
    from embody.motion import forward_kinematics

    positions, rotations = forward_kinematics(scale_motion(motion, prep.mapping.amplitude))
    return human_targets(prep.mapping, prep.skmap, prep.human, prep.solver, positions, rotations)
