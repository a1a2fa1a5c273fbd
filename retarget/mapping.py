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
    planner: optimise                   # offline: whole-trajectory optimisation, or causal (the limiter)
    collision:                          # self-collision from the MJCF's collision geoms: clearance (m)
      margin: 0.005                     # between any two the solved joints move relative to each other,
      pairs: [{bodies: [l_el_link, r_el_link], margin: 0.003}]   # per body pair where given; a hard
      weight: 100000                    # constraint of the plan, a penalty (per m^2) of the per-frame IK
    profiles:                           # named overlays of the playback settings (``--profile NAME``)
      generated: {amplitude: 0.75, smoothing_hz: 4, joint_margin_deg: 6, collision: {margin: 0.02}}

Each part of the section has one parser (``_frame``, ``_joints``, ``_bounds``, ``_points``, ``_terms``,
``_collision``, ``_playback``, ``_profiles``; ``balance`` is ``retarget.balance``'s) reading through
``embody.yamlconf.Section``: a key nobody reads is an unknown key (the closest known one named), a value
out of range names its key path, and every problem of the section is reported at once, one line. The
hand-placed ``keep_out`` boxes and ``apart`` pairs of earlier versions are refused saying what replaced
them (``REPLACED``): the MJCF's own collision geoms, ``collision``.

The playback settings (``PLAYBACK_KEYS``) say how the robot plays a motion rather than what it matches:
a profile replaces any of them and nothing else, so one robot file serves human mocap (the section as
written) and generated motion (a profile) without copying the mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from embody.yamlconf import Problems, Section, check_number, read_yaml_mapping
from retarget.balance import BalanceSettings, parse_balance
from retarget.errors import RetargetError

REPO = Path(__file__).resolve().parents[1]
SKELETON_DIR = REPO / "configs" / "skeletons"
TERM_KINDS = ("reach", "direction", "orientation")
#: What a profile may set: the settings of how a motion is played, not of what is matched.
PLAYBACK_KEYS = ("amplitude", "smoothing_hz", "joint_margin_deg", "collision")
#: Keys of earlier versions of the section, and what replaced each (an old file gets this, not a guess).
REPLACED = {
    "keep_out": "replaced by the MJCF's own collision geoms: delete it (and the points only it used) and "
                "set the clearance in retarget.collision (margin, per-pair margins, weight)",
    "apart": "replaced by the MJCF's own collision geoms (forearm against forearm is a geom pair): delete "
             "it and set that pair's clearance in retarget.collision.pairs",
}
#: ``--profile none``: the section as written, even where a command would pick a profile by default.
NO_PROFILE = "none"
#: The profile ``embody perform`` and ``embody demo`` play model-generated motion with, where the robot's
#: file defines it (else the section as written).
GENERATED_PROFILE = "generated"
#: ``retarget.planner``: how a whole motion is planned offline (``optimise``: the whole-trajectory
#: optimisation; ``causal``: the per-frame limiter, for a robot whose balance the plan cannot keep yet).
PLANNERS = ("optimise", "causal")
_AXES = {"x": 0, "y": 1, "z": 2}
#: The human skeleton file a section without ``skeleton`` uses.
DEFAULT_SKELETON = "twh"


def _axis(value: Any) -> np.ndarray:
    """``"+x"``, ``"-z"`` or three numbers -> a unit vector (3,); ``ValueError`` saying what is wrong."""
    if isinstance(value, str):
        text = value.strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        name = text.lstrip("+-")
        if name not in _AXES:
            raise ValueError(f"axis {value!r} is not one of +x, -x, +y, -y, +z, -z")
        axis = np.zeros(3)
        axis[_AXES[name]] = sign
        return axis
    try:
        axis = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"axis {value!r} must be like '+x' or three numbers") from None
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"axis {value!r} has no direction")
    return axis / norm


def parse_axis(value: Any, where: str) -> np.ndarray:
    """``"+x"``, ``"-z"`` or three numbers -> a unit vector (3,); a ``RetargetError`` naming ``where``."""
    try:
        return _axis(value)
    except ValueError as exc:
        raise RetargetError(f"{where}: {exc}") from None


def _default(cls: type, name: str) -> Any:
    """The default of dataclass field ``name``: each default is written once, on its dataclass."""
    return next(f.default for f in fields(cls) if f.name == name)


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
        problems = Problems(str(path), RetargetError)
        sec = Section(problems, data)
        name = sec.string("name", path.stem)
        up = sec.custom("up", _axis, np.array([0.0, 1.0, 0.0]))
        frame = sec.string("frame", "chest")
        bones = sec.raw("bones")
        sec.finish()
        problems.raise_if_any()
        if not isinstance(bones, dict) or not bones:
            raise RetargetError(f"{path}: 'bones' must map semantic names to BVH joint names")
        if frame not in bones:
            raise RetargetError(f"{path}: frame bone {frame!r} is not one of its bones {sorted(bones)}")
        for need in ("l_shoulder", "r_shoulder"):
            if need not in bones:
                raise RetargetError(f"{path}: bones must name {need!r} (it tells the body's left)")
        return cls(name=str(name), path=path, up=up, frame=frame,
                   bones={str(k): str(v) for k, v in bones.items()})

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
    weight: float = 1.0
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
    """The clearance (m) kept between any two collision geoms of the MJCF that the solved joints move
    relative to each other, per body pair (a pair without its own margin takes ``margin``): a hard
    constraint of the whole-trajectory plan (``retarget.optimise``) and a one-sided penalty of
    ``weight`` per square metre in the per-frame IK (``retarget.solver``; 0: the plan alone keeps it)."""

    margin: float = 0.005
    pairs: tuple[tuple[str, str, float | None], ...] = ()
    weight: float = 1e5

    def by_pair(self) -> dict[tuple[str, str], float]:
        return {(a, b): self.margin if m is None else m for a, b, m in self.pairs}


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
            "collision_margin_m": self.collision.margin,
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


# ---------------------------------------------------------------------------- playback settings
def _amplitude(sec: Section, default: float | None) -> float | None:
    """A share of the motion's size: in (0, 1]."""
    return sec.number("amplitude", default, lo=0, hi=1, lo_open=True)


def _smoothing(sec: Section, default: float | None) -> float | None:
    """A low-pass cut-off > 0 Hz, or null (no smoothing)."""
    return sec.number("smoothing_hz", default, lo=0, lo_open=True, unit="Hz")


def _joint_margin(sec: Section, default: float | None) -> float | None:
    return sec.number("joint_margin_deg", default, lo=0, hi=90, hi_open=True, unit="deg")


#: The playback settings a section and each of its profiles read, with the same checks.
_PLAYBACK = {"amplitude": _amplitude, "smoothing_hz": _smoothing, "joint_margin_deg": _joint_margin}
#: The mapping's field of each playback setting (its default is that field's).
_PLAYBACK_FIELD = {"amplitude": "amplitude", "smoothing_hz": "smoothing_hz",
                   "joint_margin_deg": "joint_margin"}


def check_amplitude(value: Any, path: str) -> float:
    """A share of the motion's size given outside a file (``--amplitude``): in (0, 1]."""
    problems = Problems(path, RetargetError)
    out = check_number(problems, "", value, lo=0, hi=1, lo_open=True)
    problems.raise_if_any()
    return float(out)


def _playback(sec: Section) -> dict[str, tuple[Any, str]]:
    """The section's own playback settings: key -> (value, key path)."""
    out = {}
    for key, read in _PLAYBACK.items():
        default = _default(RetargetMapping, _PLAYBACK_FIELD[key])
        if key == "joint_margin_deg":
            default = float(np.degrees(default))
        out[key] = (read(sec, default), sec.key(key))
    return out


def _profiles(sec: Section) -> dict[str, dict[str, tuple[Any, str]]]:
    """Every profile checked (a typo in one not used today still fails): name -> the playback keys it
    sets, each (value, key path). Values are checked as the section's own; ``collision`` may set its
    ``margin`` (the pairs with their own margin keep theirs)."""
    out: dict[str, dict[str, tuple[Any, str]]] = {}
    for name, prof in sec.items("profiles"):
        if not name or name == NO_PROFILE:
            sec.bad("profiles", f"{name!r} cannot name a profile ({NO_PROFILE!r} means no profile)")
            continue
        if not prof.data:
            prof.problems.add(prof.path, f"expected a mapping that sets some of {', '.join(PLAYBACK_KEYS)}")
            continue
        vals = {key: (read(prof, None), prof.key(key)) for key, read in _PLAYBACK.items() if prof.has(key)}
        if prof.has("collision"):
            co = prof.section("collision")
            margin = co.number("margin", None, lo=0, unit="m", required=True)
            co.finish()
            vals["collision_margin"] = (margin, co.key("margin"))
        _refuse_replaced(prof)
        prof.finish(also_known=PLAYBACK_KEYS)
        out[name] = vals
    return out


# ---------------------------------------------------------------------------- what is matched
def _frame(sec: Section) -> tuple[str, np.ndarray, np.ndarray, str]:
    """``frame: {body, forward, up, human}``: the robot's body frame and the human frame it stands for."""
    body = sec.string("body", "", required=True)
    forward = sec.custom("forward", _axis, _axis("+x"))
    up = sec.custom("up", _axis, _axis("+z"))
    human = sec.string("human", "")
    sec.finish()
    if abs(float(forward @ up)) > 1e-6:
        sec.problems.add(sec.path, "forward and up must be perpendicular")
    return body, forward, up, human


def _joints(sec: Section, robot_joints: list[str]) -> tuple[str, ...]:
    joints = sec.sequence("joints", [], required=True)
    if sec.has("joints") and not joints:
        sec.bad("joints", "expected the list of robot joints the solver moves")
    known = set(robot_joints)
    for j in joints:
        if j not in known:
            sec.bad("joints", f"{j!r} is not a joint of this robot (joints: {', '.join(robot_joints)})")
    twice = sorted({str(j) for j in joints if joints.count(j) > 1})
    if twice:
        sec.bad("joints", f"listed twice: {twice}")
    return tuple(str(j) for j in joints)


def _bounds(sec: Section, joints: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """``bounds: {JOINT: [lower, upper]}`` in degrees -> radians."""
    out = {}
    for j in list(sec.data):
        pair = sec.numbers(j, None, length=2)
        if j not in joints:
            sec.bad(j, "not one of retarget.joints")
        elif pair is not None and not pair[0] <= pair[1]:
            sec.bad(j, f"lower {pair[0]:g} > upper {pair[1]:g}")
        elif pair is not None:
            out[str(j)] = (float(np.radians(pair[0])), float(np.radians(pair[1])))
    return out


def _points(sec: Section) -> dict[str, RobotPoint]:
    """``points: {NAME: {body, pos} | {site}}``."""
    out = {}
    for name, p in sec.items("points"):
        if p.has("body") == p.has("site"):
            p.problems.add(p.path, "give exactly one of body (with optional pos) or site")
        body, site = p.string("body"), p.string("site")
        pos = p.numbers("pos", [0.0, 0.0, 0.0], length=3)
        p.finish()
        out[name] = RobotPoint(name, body, site, np.asarray(pos, dtype=np.float64))
    return out


def _terms(sec: Section, points: dict[str, RobotPoint]) -> tuple[Term, ...]:
    """``terms: {NAME: {kind, weight, ...}}``: what to match, with weights."""
    if not sec.has("terms") or not sec.data["terms"]:
        sec.bad("terms", "expected name -> {kind: reach|direction|orientation, ...}")
    terms = []
    for name, t in sec.items("terms"):
        kind = t.choice("kind", TERM_KINDS, required=True)
        weight = t.number("weight", _default(Term, "weight"), lo=0)
        fr = t.section("frame")
        frames = {"human_frame": fr.string("human", ""), "robot_frame": fr.string("robot", "")}
        fr.finish()
        if kind == "orientation":
            terms.append(Term(name, kind, weight, human=t.string("human", "", required=True),
                              robot_body=t.string("robot", "", required=True), **frames))
            t.finish()
        elif kind is not None:
            a, b = t.string("from", "", required=True), t.string("to", "", required=True)
            via = tuple(str(v) for v in t.sequence("via", []))
            for pt in (a, b, *via):
                if pt and pt not in points:
                    t.problems.add(t.path, f"point {pt!r} is not in retarget.points ({sorted(points)})")
            terms.append(Term(name, kind, weight, a=a, b=b, via=via, **frames))
            t.finish()
    return tuple(terms)


def _refuse_replaced(sec: Section) -> None:
    """A key an earlier version of the section had is one line saying what replaced it."""
    for key, why in REPLACED.items():
        if sec.has(key):
            sec.raw(key)
            sec.bad(key, why)


def _collision(sec: Section) -> CollisionSettings:
    """``collision: {margin, pairs: [{bodies: [A, B], margin}, ...], weight}`` (the bodies are checked
    against the MJCF where the geoms are read, ``retarget.collision``)."""
    margin = sec.number("margin", _default(CollisionSettings, "margin"), lo=0, unit="m")
    weight = sec.number("weight", _default(CollisionSettings, "weight"), lo=0)
    pairs = []
    for p in sec.each("pairs"):
        bodies = p.sequence("bodies", [], length=2, required=True)
        if bodies and not all(isinstance(b, str) for b in bodies):
            p.bad("bodies", f"expected [BODY, BODY], got {bodies!r}")
        pair_margin = p.number("margin", None, lo=0, unit="m")
        p.finish()
        if len(bodies) == 2:
            pairs.append((str(bodies[0]), str(bodies[1]), pair_margin))
    sec.finish()
    return CollisionSettings(margin, tuple(pairs), weight)


def parse_mapping(raw: Any, source: str, robot_joints: list[str],
                  profile: str | None = None) -> RetargetMapping:
    """Check a robot's ``retarget:`` section against its joint list and turn it into a mapping, with the
    playback settings of ``profile`` (one of ``retarget.profiles``; None or ``"none"``: the section's).
    Every problem of the section is reported at once (one ``RetargetError``, one line)."""
    if not isinstance(raw, dict) or not raw:
        raise RetargetError(f"{source}: retarget: section missing or empty; the robot cannot be "
                            f"retargeted to")
    problems = Problems(source, RetargetError)
    sec = Section(problems, raw, "retarget")
    frame_body, forward, up, human_frame = _frame(sec.section("frame", required=True))
    joints = _joints(sec, robot_joints)
    bounds = _bounds(sec.section("bounds"), joints)
    points = _points(sec)
    terms = _terms(sec, points)
    collision = _collision(sec.section("collision"))
    playback = _playback(sec)
    profiles = _profiles(sec)
    solve = {name: sec.number(name, _default(RetargetMapping, name), lo=0)
             for name in ("posture_weight", "continuity_weight", "damping")}
    iterations = sec.integer("iterations", _default(RetargetMapping, "iterations"), lo=1)
    planner = sec.choice("planner", PLANNERS, _default(RetargetMapping, "planner"))
    skeleton = sec.string("skeleton", DEFAULT_SKELETON)
    balance = sec.raw("balance")  # retarget/balance.py's sub-section: parsed there, below
    _refuse_replaced(sec)
    sec.finish()
    problems.raise_if_any()

    chosen: dict[str, tuple[Any, str]] = {}
    if profile is not None and profile != NO_PROFILE:
        if profile not in profiles:
            have = ", ".join(profiles) or "none defined"
            raise RetargetError(f"{source}: retarget.profiles: no profile {profile!r} (profiles: {have})")
        chosen = profiles[profile]
    else:
        profile = None
    played = {**playback, **chosen}
    if "collision_margin" in chosen:
        collision = replace(collision, margin=chosen["collision_margin"][0])
    keys = {k: path for k, (_, path) in played.items()}
    keys.setdefault("collision_margin", "retarget.collision.margin")
    return RetargetMapping(
        skeleton=skeleton,
        frame_body=frame_body,
        frame_forward=forward,
        frame_up=up,
        human_frame=human_frame,
        joints=joints,
        bounds=bounds,
        points=points,
        terms=terms,
        iterations=iterations,
        smoothing_hz=played["smoothing_hz"][0],
        amplitude=played["amplitude"][0],
        joint_margin=float(np.radians(played["joint_margin_deg"][0])),
        profile=profile,
        profiles=tuple(profiles),
        keys=keys,
        source=source,
        collision=collision,
        planner=planner,
        balance=parse_balance(balance, source),
        **solve,
    )
