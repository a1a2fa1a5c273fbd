"""The retargeting mapping as data: a skeleton file (human bone names) plus a robot's ``retarget:`` section.

Both sides speak one small vocabulary of semantic names (``l_shoulder``, ``l_wrist``, ``head``, ...):
``configs/skeletons/<name>.yaml`` says which BVH joint each name is on a given human skeleton, and the
robot YAML's ``retarget:`` section says which MJCF body (plus an offset) or site it is on the robot,
which terms to match with which weights, and which robot joints the solver may move. Nothing here
knows any particular robot; a bad file is refused with one line naming the file and the entry.

Robot ``retarget:`` section::

    skeleton: twh                       # default human skeleton file in configs/skeletons/
    frame: {body: body_link, forward: "+x", up: "+z", human: "heading:chest"}
        # the robot's body frame (axes in that body) and the human frame it stands for: a bone of the
        # skeleton file, or ``heading:BONE`` (the bone's turn about the vertical only, for robots that
        # cannot lean); default the skeleton file's ``frame``
    joints: [head_pan, l_sho_pitch, ...]                # robot joints the solver moves (others held)
    bounds: {l_el: [-158, 0]}                           # optional, degrees: narrower than the servo
        # limits where the rest of a joint's range is a second solution branch (an elbow bending back)
    points:                                             # semantic name -> MJCF body + offset (m) or site
      l_shoulder: {body: l_sho_pitch_link}
      l_wrist: {body: l_el_link, pos: [-0.019, 0.145, 0.0]}
    terms:                                              # what to match, in the frame, with weights
      l_hand: {kind: reach, from: l_shoulder, to: l_wrist, via: [l_elbow], weight: 10}
      l_upper_arm: {kind: direction, from: l_shoulder, to: l_elbow, weight: 1}
      head: {kind: orientation, human: head, robot: head_tilt_link, weight: 1}
    posture_weight: 0.02                # pulls joints no term observes towards the robot's rest pose
    continuity_weight: 0.05             # pulls each frame towards the previous one (no branch jumps)
    smoothing_hz: null                  # optional low-pass cut-off for the joint trajectories
    amplitude: 1.0                      # share of the motion's rotations (from rest) the robot plays
    joint_margin_deg: 0                 # stay this far inside each solved joint's servo limits
    keep_out: {bodies: [body_link, ...], points: [l_elbow, ...], margin: 0.03, weight: 1000}
        # self-collision: the points stay ``margin`` outside the boxes around those bodies' collision
        # geoms (taken at the hold pose, in the frame body; the bodies must not move with solved joints)
    apart: {pairs: [[l_wrist, r_wrist]], distance: 0.05, weight: 1000}   # keep point pairs apart
    planner: optimise                   # offline: whole-trajectory optimisation, or causal (the limiter)
    collision:                          # offline/look-ahead optimisation: hard clearance between the
      margin: 0.005                     # MJCF's collision geoms (m), per body pair where given
      pairs: [{bodies: [l_el_link, r_el_link], margin: 0.003}]
    profiles:                           # named overlays of the playback settings (``--profile NAME``)
      generated: {amplitude: 0.75, smoothing_hz: 4, joint_margin_deg: 6, keep_out: {margin: 0.04}}

The playback settings (``PLAYBACK_KEYS``) say how the robot plays a motion rather than what it matches:
a profile replaces any of them and nothing else, so one robot file serves human mocap (the section as
written) and generated motion (a profile) without copying the mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from embody.yamlconf import Problems, Section, read_yaml_mapping
from retarget.balance import BalanceSettings, parse_balance
from retarget.errors import RetargetError

REPO = Path(__file__).resolve().parents[1]
SKELETON_DIR = REPO / "configs" / "skeletons"
TERM_KINDS = ("reach", "direction", "orientation")
#: What a profile may set: the settings of how a motion is played, not of what is matched.
PLAYBACK_KEYS = ("amplitude", "smoothing_hz", "joint_margin_deg", "keep_out")
#: ``--profile none``: the section as written, even where a command would pick a profile by default.
NO_PROFILE = "none"
#: The profile ``embody perform`` and ``embody demo`` play model-generated motion with, where the robot's
#: file defines it (else the section as written).
GENERATED_PROFILE = "generated"
_AXES = {"x": 0, "y": 1, "z": 2}
#: The keys each part of the files may hold (anything else is refused, naming the closest of these).
SKELETON_KEYS = ("name", "up", "frame", "bones")
SECTION_KEYS = ("skeleton", "frame", "joints", "bounds", "points", "terms", "posture_weight",
                "continuity_weight", "damping", "iterations", "smoothing_hz", "keep_out", "apart",
                "collision", "planner", "amplitude", "joint_margin_deg", "profiles", "balance")
#: ``retarget.planner``: how a whole motion is planned offline (``optimise``: the whole-trajectory
#: optimisation; ``causal``: the per-frame limiter, for a robot whose balance the plan cannot keep yet).
PLANNERS = ("optimise", "causal")
FRAME_KEYS = ("body", "forward", "up", "human")
POINT_KEYS = ("body", "site", "pos")
TERM_KEYS = ("kind", "weight", "from", "to", "via", "human", "robot", "frame")
TERM_FRAME_KEYS = ("human", "robot")
KEEP_OUT_KEYS = ("bodies", "points", "margin", "weight")
APART_KEYS = ("pairs", "distance", "weight")
COLLISION_KEYS = ("margin", "pairs")
COLLISION_PAIR_KEYS = ("bodies", "margin")


def refuse_unknown(data: Any, known: tuple[str, ...], source: str, path: str) -> None:
    """A mapping's keys outside ``known`` are an error naming the key path and the closest known key
    (``embody.yamlconf``'s check, shared by every configuration file)."""
    if not isinstance(data, dict):
        return
    problems = Problems(source, RetargetError)
    Section(problems, data, path).finish(also_known=known)
    problems.raise_if_any()


def _refuse_unknown_in_section(raw: dict, source: str) -> None:
    refuse_unknown(raw, SECTION_KEYS, source, "retarget")
    refuse_unknown(raw.get("frame"), FRAME_KEYS, source, "retarget.frame")
    for group, keys in (("points", POINT_KEYS), ("terms", TERM_KEYS)):
        items = raw.get(group)
        for name, item in (items.items() if isinstance(items, dict) else ()):
            refuse_unknown(item, keys, source, f"retarget.{group}.{name}")
            if group == "terms" and isinstance(item, dict):
                refuse_unknown(item.get("frame"), TERM_FRAME_KEYS, source, f"retarget.terms.{name}.frame")
    refuse_unknown(raw.get("keep_out"), KEEP_OUT_KEYS, source, "retarget.keep_out")
    refuse_unknown(raw.get("apart"), APART_KEYS, source, "retarget.apart")
    coll = raw.get("collision")
    refuse_unknown(coll, COLLISION_KEYS, source, "retarget.collision")
    if isinstance(coll, dict) and isinstance(coll.get("pairs"), list):
        for i, pair in enumerate(coll["pairs"]):
            refuse_unknown(pair, COLLISION_PAIR_KEYS, source, f"retarget.collision.pairs[{i}]")


def parse_axis(value: Any, where: str) -> np.ndarray:
    """``"+x"``, ``"-z"`` or three numbers -> a unit vector (3,)."""
    if isinstance(value, str):
        text = value.strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        name = text.lstrip("+-")
        if name not in _AXES:
            raise RetargetError(f"{where}: axis {value!r} is not one of +x, -x, +y, -y, +z, -z")
        axis = np.zeros(3)
        axis[_AXES[name]] = sign
        return axis
    try:
        axis = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise RetargetError(f"{where}: axis {value!r} must be like '+x' or three numbers") from None
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm < 1e-9:
        raise RetargetError(f"{where}: axis {value!r} has no direction")
    return axis / norm


@dataclass(frozen=True)
class SkeletonMap:
    """Which BVH joint each semantic name is on one human skeleton, and how its rest pose is oriented."""

    name: str
    path: Path
    up: np.ndarray
    frame: str
    bones: dict[str, str]

    @classmethod
    def load(cls, name_or_path: str | Path) -> SkeletonMap:
        """``"twh"`` -> ``configs/skeletons/twh.yaml``; any existing path works too."""
        path = Path(name_or_path)
        if not path.suffix:
            path = SKELETON_DIR / f"{name_or_path}.yaml"
        data = read_yaml_mapping(path, RetargetError, "skeleton mapping file")
        refuse_unknown(data, SKELETON_KEYS, str(path), "")
        bones = data.get("bones")
        if not isinstance(bones, dict) or not bones:
            raise RetargetError(f"{path}: 'bones' must map semantic names to BVH joint names")
        frame = str(data.get("frame", "chest"))
        if frame not in bones:
            raise RetargetError(f"{path}: frame bone {frame!r} is not one of its bones {sorted(bones)}")
        for need in ("l_shoulder", "r_shoulder"):
            if need not in bones:
                raise RetargetError(f"{path}: bones must name {need!r} (it tells the body's left)")
        return cls(
            name=str(data.get("name", path.stem)),
            path=path,
            up=parse_axis(data.get("up", "+y"), f"{path}: up"),
            frame=frame,
            bones={str(k): str(v) for k, v in bones.items()},
        )

    def bone(self, semantic: str, where: str) -> str:
        try:
            return self.bones[semantic]
        except KeyError:
            raise RetargetError(
                f"{where}: {semantic!r} is not a bone of skeleton mapping {self.path.name} "
                f"(it has {sorted(self.bones)})"
            ) from None

    def resolve(self, joint_names: list[str], needed: list[str], source: str) -> dict[str, int]:
        """Semantic name -> joint index in a motion's skeleton; a missing bone is named in the error."""
        index = {n: i for i, n in enumerate(joint_names)}
        out = {}
        for sem in needed:
            bvh = self.bone(sem, source)
            if bvh not in index:
                raise RetargetError(
                    f"{source}: skeleton has no joint {bvh!r} (the {sem!r} bone of skeleton mapping "
                    f"{self.path.name}); pick another skeleton mapping with --skeleton"
                )
            out[sem] = index[bvh]
        return out


@dataclass(frozen=True)
class RobotPoint:
    """A point on the robot: a site, or a body plus an offset (metres) in that body's frame."""

    name: str
    body: str | None
    site: str | None
    pos: np.ndarray


@dataclass(frozen=True)
class Term:
    """One thing to match. ``reach``: vector from ``a`` to ``b`` as a fraction of the chain length
    (direction and reach); ``direction``: unit vector from ``a`` to ``b``; ``orientation``: the human
    bone's rotation (relative to rest, in the frame) applied to the robot body (relative to its zero pose).
    """

    name: str
    kind: str
    weight: float
    a: str = ""
    b: str = ""
    via: tuple[str, ...] = ()
    human: str = ""
    robot_body: str = ""
    human_frame: str = ""
    robot_frame: str = ""

    @property
    def chain(self) -> tuple[str, ...]:
        return (self.a, *self.via, self.b)


@dataclass(frozen=True)
class CollisionSettings:
    """The clearance the whole-trajectory optimisation keeps between any two collision geoms of the
    MJCF that the solved joints move relative to each other (``retarget.optimise``), per body pair."""

    margin: float = 0.005
    pairs: tuple[tuple[str, str, float], ...] = ()

    def by_pair(self) -> dict[tuple[str, str], float]:
        return {(a, b): m for a, b, m in self.pairs}


@dataclass(frozen=True)
class RetargetMapping:
    skeleton: str
    frame_body: str
    frame_forward: np.ndarray
    frame_up: np.ndarray
    human_frame: str
    joints: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    points: dict[str, RobotPoint]
    terms: tuple[Term, ...]
    posture_weight: float = 0.02
    continuity_weight: float = 0.05
    damping: float = 1e-4
    iterations: int = 4
    smoothing_hz: float | None = None
    keep_out: dict | None = None  # {bodies, points, margin, weight}: stay out of those bodies' geoms
    apart: dict | None = None  # {pairs, distance, weight}: keep point pairs apart
    amplitude: float = 1.0  # non-root rotations (exp-maps) scaled by this toward the rest pose
    joint_margin: float = 0.0  # rad: solved joints stay this far inside their servo limits
    profile: str | None = None  # the profile overlaid on the section, if any
    profiles: tuple[str, ...] = ()  # every profile the section defines
    keys: dict = field(default_factory=dict)  # playback key -> its YAML key path (for errors)
    source: str = "retarget"
    collision: CollisionSettings = CollisionSettings()
    planner: str = PLANNERS[0]
    balance: BalanceSettings | None = None  # retarget.balance (retarget/balance.py parses it)

    def playback(self) -> dict:
        """The playback settings as the reports record them (``retarget_motion``'s ``playback``)."""
        return {
            "profile": self.profile,
            "amplitude": self.amplitude,
            "smoothing_hz": self.smoothing_hz,
            "joint_margin_deg": round(float(np.degrees(self.joint_margin)), 9),
            "keep_out_margin_m": None if self.keep_out is None else self.keep_out["margin"],
        }

    def with_overrides(self, amplitude: float | None = None) -> RetargetMapping:
        """This mapping with a command-line ``--amplitude`` over the file's (checked like it)."""
        if amplitude is None:
            return self
        value = check_amplitude(amplitude, "--amplitude")
        return replace(self, amplitude=value, keys={**self.keys, "amplitude": "--amplitude"})

    def human_names(self) -> list[str]:
        """Semantic human bones the terms read (points and orientation bones; frames separately)."""
        names: list[str] = []
        for t in self.terms:
            names += list(t.chain) if t.kind != "orientation" else [t.human]
        return list(dict.fromkeys(n for n in names if n))


def _number(raw: dict, key: str, default: float, where: str, minimum: float = 0.0) -> float:
    value = raw.get(key, default)
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise RetargetError(f"{where}: {key} must be a number, got {value!r}") from None
    if not np.isfinite(value) or value < minimum:
        raise RetargetError(f"{where}: {key} must be a finite number >= {minimum}, got {value}")
    return value


def _setting(raw: dict, key: str, default: float, path: str) -> float:
    """A playback value, its error naming the full key path (``op3.yaml: retarget.amplitude: ...``)."""
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise RetargetError(f"{path}: expected a number, got {value!r}")
    return float(value)


def check_amplitude(value: Any, path: str) -> float:
    """A share of the motion's size: in (0, 1]."""
    value = _setting({"v": value}, "v", 1.0, path)
    if not 0.0 < value <= 1.0:
        raise RetargetError(f"{path}: must be in (0, 1] (the share of the motion's size played), "
                            f"got {value:g}")
    return value


def _joint_margin(raw: dict, path: str) -> float:
    value = _setting(raw, "joint_margin_deg", 0.0, path)
    if not 0.0 <= value < 90.0:
        raise RetargetError(f"{path}: must be >= 0 and below 90 degrees, got {value:g}")
    return value


def _smoothing(raw: dict, path: str) -> float | None:
    if raw.get("smoothing_hz") is None:
        return None
    value = _setting(raw, "smoothing_hz", 0.0, path)
    if value <= 0.0:
        raise RetargetError(f"{path}: must be a cut-off frequency > 0 Hz (or null: no smoothing), "
                            f"got {value:g}")
    return value


def _keep_out_margin(raw: dict, default: float, path: str) -> float:
    value = _setting(raw, "margin", default, path)
    if value < 0.0:
        raise RetargetError(f"{path}: must be >= 0 metres, got {value:g}")
    return value


def _profiles(raw: dict, where: str) -> dict[str, dict]:
    """Every profile checked (a typo in one not used today still fails): name -> the keys it sets,
    each with its key path. Values are checked as the section's own; ``keep_out`` may set ``margin``."""
    profiles = raw.get("profiles")
    if profiles is None:
        return {}
    pw = f"{where}.profiles"
    if not isinstance(profiles, dict):
        raise RetargetError(f"{pw}: expected name -> {{{', '.join(PLAYBACK_KEYS)}}}")
    out: dict[str, dict] = {}
    for name, prof in profiles.items():
        kw = f"{pw}.{name}"
        if not isinstance(name, str) or not name or name == NO_PROFILE:
            raise RetargetError(f"{pw}: {name!r} cannot name a profile ({NO_PROFILE!r} means no profile)")
        if not isinstance(prof, dict) or not prof:
            raise RetargetError(f"{kw}: expected a mapping that sets some of {', '.join(PLAYBACK_KEYS)}")
        for key in prof:
            if key not in PLAYBACK_KEYS:
                raise RetargetError(f"{kw}.{key}: a profile sets only {', '.join(PLAYBACK_KEYS)} "
                                    f"(the mapping itself is the section's)")
        vals: dict[str, tuple[Any, str]] = {}
        if "amplitude" in prof:
            vals["amplitude"] = (check_amplitude(prof["amplitude"], f"{kw}.amplitude"), f"{kw}.amplitude")
        if "smoothing_hz" in prof:
            vals["smoothing_hz"] = (_smoothing(prof, f"{kw}.smoothing_hz"), f"{kw}.smoothing_hz")
        if "joint_margin_deg" in prof:
            path = f"{kw}.joint_margin_deg"
            vals["joint_margin_deg"] = (_joint_margin(prof, path), path)
        if "keep_out" in prof:
            ko = prof["keep_out"]
            if not isinstance(ko, dict) or set(ko) != {"margin"}:
                raise RetargetError(f"{kw}.keep_out: a profile sets only {{margin: m}} of keep_out")
            if not isinstance(raw.get("keep_out"), dict):
                raise RetargetError(f"{kw}.keep_out: {where} has no keep_out for the profile to change")
            path = f"{kw}.keep_out.margin"
            vals["keep_out_margin"] = (_keep_out_margin(ko, 0.0, path), path)
        out[name] = vals
    return out


def parse_mapping(raw: Any, source: str, robot_joints: list[str],
                  profile: str | None = None) -> RetargetMapping:
    """Check a robot's ``retarget:`` section against its joint list and turn it into a mapping, with the
    playback settings of ``profile`` (one of ``retarget.profiles``; None or ``"none"``: the section's)."""
    where = f"{source}: retarget"
    if not isinstance(raw, dict) or not raw:
        raise RetargetError(f"{where}: section missing or empty; the robot cannot be retargeted to")
    _refuse_unknown_in_section(raw, source)
    frame = raw.get("frame")
    if not isinstance(frame, dict) or "body" not in frame:
        raise RetargetError(f"{where}.frame: expected {{body: NAME, forward: '+x', up: '+z'}}")
    forward = parse_axis(frame.get("forward", "+x"), f"{where}.frame.forward")
    up = parse_axis(frame.get("up", "+z"), f"{where}.frame.up")
    if abs(float(forward @ up)) > 1e-6:
        raise RetargetError(f"{where}.frame: forward and up must be perpendicular")

    joints = raw.get("joints")
    if not isinstance(joints, list) or not joints:
        raise RetargetError(f"{where}.joints: expected the list of robot joints the solver moves")
    known = set(robot_joints)
    for j in joints:
        if j not in known:
            raise RetargetError(
                f"{where}.joints: {j!r} is not a joint of this robot (joints: {', '.join(robot_joints)})"
            )
    bounds = {}
    for j, b in (raw.get("bounds") or {}).items():
        if j not in joints:
            raise RetargetError(f"{where}.bounds: {j!r} is not one of retarget.joints")
        try:
            lo_deg, hi_deg = (float(x) for x in b)
        except (TypeError, ValueError):
            raise RetargetError(f"{where}.bounds.{j}: expected [lower, upper] in degrees") from None
        if not lo_deg <= hi_deg:
            raise RetargetError(f"{where}.bounds.{j}: lower {lo_deg} > upper {hi_deg}")
        bounds[str(j)] = (np.radians(lo_deg), np.radians(hi_deg))
    if len(set(joints)) != len(joints):
        twice = sorted({j for j in joints if joints.count(j) > 1})
        raise RetargetError(f"{where}.joints: listed twice: {twice}")

    points_raw = raw.get("points") or {}
    if not isinstance(points_raw, dict):
        raise RetargetError(
            f"{where}.points: expected name -> {{body: NAME, pos: [x, y, z]}} or {{site: NAME}}"
        )
    points = {}
    for name, p in points_raw.items():
        if not isinstance(p, dict) or ("body" in p) == ("site" in p):
            raise RetargetError(
                f"{where}.points.{name}: give exactly one of body (with optional pos) or site"
            )
        pos = np.asarray(p.get("pos", [0.0, 0.0, 0.0]), dtype=np.float64)
        if pos.shape != (3,) or not np.isfinite(pos).all():
            raise RetargetError(f"{where}.points.{name}: pos must be three finite numbers (metres)")
        points[str(name)] = RobotPoint(str(name), p.get("body"), p.get("site"), pos)

    terms_raw = raw.get("terms")
    if not isinstance(terms_raw, dict) or not terms_raw:
        raise RetargetError(f"{where}.terms: expected name -> {{kind: reach|direction|orientation, ...}}")
    terms = []
    for name, t in terms_raw.items():
        tw = f"{where}.terms.{name}"
        if not isinstance(t, dict) or t.get("kind") not in TERM_KINDS:
            raise RetargetError(f"{tw}: kind must be one of {', '.join(TERM_KINDS)}")
        weight = _number(t, "weight", 1.0, tw)
        fr = t.get("frame") or {}
        if t["kind"] == "orientation":
            if not t.get("human") or not t.get("robot"):
                raise RetargetError(f"{tw}: an orientation term needs human: BONE and robot: BODY")
            term = Term(str(name), "orientation", weight, human=str(t["human"]), robot_body=str(t["robot"]),
                        human_frame=str(fr.get("human", "")), robot_frame=str(fr.get("robot", "")))
        else:
            a, b = t.get("from"), t.get("to")
            via = tuple(str(v) for v in (t.get("via") or ()))
            for pt in (a, b, *via):
                if pt not in points:
                    raise RetargetError(f"{tw}: point {pt!r} is not in {where}.points ({sorted(points)})")
            term = Term(str(name), t["kind"], weight, a=str(a), b=str(b), via=via,
                        human_frame=str(fr.get("human", "")), robot_frame=str(fr.get("robot", "")))
        terms.append(term)

    smoothing = _smoothing(raw, f"{where}.smoothing_hz")
    amplitude = check_amplitude(raw.get("amplitude", 1.0), f"{where}.amplitude")
    margin_deg = _joint_margin(raw, f"{where}.joint_margin_deg")
    keys = {k: f"{where}.{k}" for k in ("amplitude", "smoothing_hz", "joint_margin_deg")}
    keys["keep_out_margin"] = f"{where}.keep_out.margin"
    profiles = _profiles(raw, where)
    chosen: dict[str, tuple[Any, str]] = {}
    if profile is not None and profile != NO_PROFILE:
        if profile not in profiles:
            have = ", ".join(profiles) or "none defined"
            raise RetargetError(f"{where}.profiles: no profile {profile!r} (profiles: {have})")
        chosen = profiles[profile]
    else:
        profile = None
    amplitude = chosen.get("amplitude", (amplitude,))[0]
    smoothing = chosen.get("smoothing_hz", (smoothing,))[0]
    margin_deg = chosen.get("joint_margin_deg", (margin_deg,))[0]
    keys.update({k: path for k, (_, path) in chosen.items()})
    iterations = int(_number(raw, "iterations", 4, where, minimum=1))
    keep_out = raw.get("keep_out")
    if keep_out is not None:
        kw = f"{where}.keep_out"
        if not isinstance(keep_out, dict) or not keep_out.get("bodies") or not keep_out.get("points"):
            raise RetargetError(f"{kw}: expected {{bodies: [BODY, ...], points: [POINT, ...], margin: m}}")
        for pt in keep_out["points"]:
            if pt not in points:
                raise RetargetError(f"{kw}.points: {pt!r} is not in {where}.points")
        keep_out = {"bodies": [str(b) for b in keep_out["bodies"]],
                    "points": [str(x) for x in keep_out["points"]],
                    "margin": _keep_out_margin(keep_out, 0.02, f"{kw}.margin"),
                    "weight": _number(keep_out, "weight", 100.0, kw)}
        if "keep_out_margin" in chosen:
            keep_out["margin"] = chosen["keep_out_margin"][0]
    apart = raw.get("apart")
    if apart is not None:
        aw = f"{where}.apart"
        pairs = apart.get("pairs") if isinstance(apart, dict) else None
        if not pairs or not all(isinstance(pr, list) and len(pr) == 2 for pr in pairs):
            raise RetargetError(f"{aw}: expected {{pairs: [[POINT, POINT], ...], distance: m}}")
        for pt in (x for pr in pairs for x in pr):
            if pt not in points:
                raise RetargetError(f"{aw}.pairs: {pt!r} is not in {where}.points")
        apart = {"pairs": [(str(a), str(b)) for a, b in pairs],
                 "distance": _number(apart, "distance", 0.05, aw),
                 "weight": _number(apart, "weight", 100.0, aw)}
    return RetargetMapping(
        skeleton=str(raw.get("skeleton", "twh")),
        frame_body=str(frame["body"]),
        frame_forward=forward,
        frame_up=up,
        human_frame=str(frame.get("human", "")),
        joints=tuple(str(j) for j in joints),
        bounds=bounds,
        points=points,
        terms=tuple(terms),
        posture_weight=_number(raw, "posture_weight", 0.02, where),
        continuity_weight=_number(raw, "continuity_weight", 0.05, where),
        damping=_number(raw, "damping", 1e-4, where),
        iterations=iterations,
        smoothing_hz=smoothing,
        keep_out=keep_out,
        apart=apart,
        amplitude=amplitude,
        joint_margin=float(np.radians(margin_deg)),
        profile=profile,
        profiles=tuple(profiles),
        keys=keys,
        source=source,
        collision=_collision(raw.get("collision"), f"{where}.collision"),
        planner=_planner(raw.get("planner", PLANNERS[0]), f"{where}.planner"),
        balance=parse_balance(raw.get("balance"), source),
    )


def _planner(value: Any, where: str) -> str:
    if value not in PLANNERS:
        raise RetargetError(f"{where}: must be one of {', '.join(PLANNERS)}, got {value!r}")
    return str(value)


def _collision(raw: Any, where: str) -> CollisionSettings:
    if raw is None:
        return CollisionSettings()
    if not isinstance(raw, dict):
        raise RetargetError(f"{where}: expected {{margin: m, pairs: [{{bodies: [A, B], margin: m}}, ...]}}")
    default = CollisionSettings.margin
    margin = _keep_out_margin(raw, default, f"{where}.margin")
    pairs = []
    for i, p in enumerate(raw.get("pairs") or ()):
        pw = f"{where}.pairs[{i}]"
        bodies = p.get("bodies") if isinstance(p, dict) else None
        if not isinstance(bodies, list) or len(bodies) != 2 or not all(isinstance(b, str) for b in bodies):
            raise RetargetError(f"{pw}: expected {{bodies: [BODY, BODY], margin: m}}")
        pairs.append((bodies[0], bodies[1], _keep_out_margin(p, margin, f"{pw}.margin")))
    return CollisionSettings(margin, tuple(pairs))
