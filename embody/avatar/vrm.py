"""Human skeleton -> VRM humanoid bones: rotations relative to the VRM T-pose.

A VRM avatar (and every VMC receiver: VSeeFace, Warudo, VMagicMirror, EVMC4U, three-vrm) poses its
humanoid bones by *local rotations relative to its normalised T-pose*: identity everywhere is the
T-pose, arms straight out along the avatar's sides. A BVH skeleton has more (or other) joints than the
VRM humanoid: TWH has a scapula joint between the shoulder and the arm, twist joints in the upper arm
and the forearm, four spine joints. ``configs/skeletons/vrm_<name>.yaml`` says, as data, which chain
of source joints each VRM bone stands for and where that chain ends (the joint or End Site where the
next VRM bone starts).

The rest-pose alignment is computed once from the source's T-pose (its rest pose, or the rest pose
turned by the file's ``tpose:`` corrections for skeletons such as ZEGGS whose rest pose is not one):

- ``Q(t) = G_last(t) G_last_tpose^-1`` is how the chain's last joint turned from the T-pose (it
  carries the twist joints' roll, so composed twist/scapula rotations are kept);
- ``C(t)`` is the shortest-arc turn that puts ``Q(t)`` applied to the T-pose chain direction onto the
  chain's actual direction start -> end at frame t (identity when the intermediate joints add no
  bend; exact when they do);
- ``A`` (``align: direction``) is the fixed turn from the VRM T-pose direction of the bone (e.g. +X for
  the left upper arm) onto the source's T-pose direction, so the bone *points where the human's
  bone points*; ``align: rest`` keeps ``A = I``: the bone turns as the source bone turned from its
  T-pose (hips, torso, neck, head, shoulders, feet, thumbs: bones whose source T-pose direction is a
  detail of how the mocap skeleton was built, not a pose: TWH's neck leans 27 degrees forward and its
  arm joint sits 18 degrees below the clavicle; copying those would bend a straight avatar).

World rotation ``W = C Q A``; the VRM local rotation is ``W_parent^-1 W``. The result is in the BVH /
``embody.motion`` frame (right-handed, Y up, the character facing +Z, its left along +X);
``embody.avatar.handedness`` converts it to Unity's left-handed frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from embody.avatar.errors import AvatarError
from embody.motion import Motion, Skeleton, forward_kinematics
from embody.yamlconf import Problems, Section, closest, read_yaml_mapping

REPO = Path(__file__).resolve().parents[2]
#: ``vrm_<name>.yaml`` files live beside the retarget engineer's ``<name>.yaml`` skeleton files.
SKELETON_DIR = REPO / "configs" / "skeletons"
END_SITE = "end_site"
ALIGNS = ("direction", "rest")


def _vrm_table() -> list[tuple[str, str | None, tuple[float, float, float]]]:
    """VRM humanoid bones (VRM 0.x names = Unity HumanBodyBones), parent, T-pose direction (BVH frame).

    Parents come before children. Directions are the idealised VRM T-pose: spine and head up (+Y),
    arms and fingers straight out sideways (+X is the character's left), thumbs out and forward,
    legs down, toes forward. Bones whose direction means nothing (hips, eyes) get +Y / +Z.
    """
    rows: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("hips", None, (0.0, 1.0, 0.0)),
        ("spine", "hips", (0.0, 1.0, 0.0)),
        ("chest", "spine", (0.0, 1.0, 0.0)),
        ("upperChest", "chest", (0.0, 1.0, 0.0)),
        ("neck", "upperChest", (0.0, 1.0, 0.0)),
        ("head", "neck", (0.0, 1.0, 0.0)),
        ("jaw", "head", (0.0, -0.5, 0.866)),
        ("leftEye", "head", (0.0, 0.0, 1.0)),
        ("rightEye", "head", (0.0, 0.0, 1.0)),
    ]
    for side, s in (("left", 1.0), ("right", -1.0)):
        rows += [
            (f"{side}Shoulder", "upperChest", (s, 0.0, 0.0)),
            (f"{side}UpperArm", f"{side}Shoulder", (s, 0.0, 0.0)),
            (f"{side}LowerArm", f"{side}UpperArm", (s, 0.0, 0.0)),
            (f"{side}Hand", f"{side}LowerArm", (s, 0.0, 0.0)),
        ]
        thumb = (s * 0.7071, 0.0, 0.7071)
        rows += [
            (f"{side}ThumbProximal", f"{side}Hand", thumb),
            (f"{side}ThumbIntermediate", f"{side}ThumbProximal", thumb),
            (f"{side}ThumbDistal", f"{side}ThumbIntermediate", thumb),
        ]
        for finger in ("Index", "Middle", "Ring", "Little"):
            rows += [
                (f"{side}{finger}Proximal", f"{side}Hand", (s, 0.0, 0.0)),
                (f"{side}{finger}Intermediate", f"{side}{finger}Proximal", (s, 0.0, 0.0)),
                (f"{side}{finger}Distal", f"{side}{finger}Intermediate", (s, 0.0, 0.0)),
            ]
    for side in ("left", "right"):
        rows += [
            (f"{side}UpperLeg", "hips", (0.0, -1.0, 0.0)),
            (f"{side}LowerLeg", f"{side}UpperLeg", (0.0, -1.0, 0.0)),
            (f"{side}Foot", f"{side}LowerLeg", (0.0, -0.5, 0.866)),
            (f"{side}Toes", f"{side}Foot", (0.0, 0.0, 1.0)),
        ]
    return rows


_TABLE = _vrm_table()
#: VRM humanoid bone names in hierarchy order (parents first).
VRM_BONES: tuple[str, ...] = tuple(r[0] for r in _TABLE)
VRM_PARENT: dict[str, str | None] = {r[0]: r[1] for r in _TABLE}
VRM_TPOSE_DIRECTION: dict[str, np.ndarray] = {
    r[0]: np.asarray(r[2]) / np.linalg.norm(r[2]) for r in _TABLE
}
#: Bones a VRM 1.0 humanoid must have; a mapping has to provide them all.
VRM_REQUIRED = (
    "hips", "spine", "head",
    "leftUpperArm", "leftLowerArm", "leftHand", "rightUpperArm", "rightLowerArm", "rightHand",
    "leftUpperLeg", "leftLowerLeg", "leftFoot", "rightUpperLeg", "rightLowerLeg", "rightFoot",
)  # fmt: skip


def unity_bone_name(vrm_name: str) -> str:
    """VRM 0.x humanoid name -> Unity ``HumanBodyBones`` name, which VMC ``/Bone/Pos`` carries."""
    return vrm_name[0].upper() + vrm_name[1:]


# ----------------------------------------------------------------------------------- the mapping file
@dataclass(frozen=True)
class BoneMap:
    """One VRM bone: the source joints it collapses (parent first), where it ends, how it is aligned."""

    vrm: str
    joints: tuple[str, ...]
    end: str | None
    align: str
    direction: np.ndarray  # VRM T-pose direction of the bone, BVH frame, unit


@dataclass(frozen=True)
class VRMMapping:
    """A ``configs/skeletons/vrm_<name>.yaml``: VRM bones (hierarchy order) and the T-pose corrections."""

    name: str
    path: Path
    bones: tuple[BoneMap, ...]
    tpose: dict[str, np.ndarray]  # source joint -> local rotvec (rad) that turns its rest pose to a T-pose

    @property
    def bone_names(self) -> list[str]:
        return [b.vrm for b in self.bones]

    def source_joints(self) -> set[str]:
        names = {j for b in self.bones for j in b.joints}
        names |= {b.end for b in self.bones if b.end not in (None, END_SITE)}
        return names | set(self.tpose)

    def without(self, omit: list[str] | tuple[str, ...]) -> VRMMapping:
        """The mapping minus optional bones an avatar lacks (e.g. ``upperChest``, ``leftToes``).

        A dropped bone that continues its VRM parent's chain is merged into it (the parent's chain runs
        on to the dropped bone's end, so ``chest`` then spans spine2 -> neck), which keeps the parent
        pointing where the whole human segment points; others (fingers, toes) are simply not sent.
        Rotations stay exact either way: each bone's local rotation is taken from world rotations.
        """
        names = self.bone_names
        lookup = {n.lower(): n for n in names} | {n.lower(): n for n in VRM_BONES}
        drop = []
        for raw in omit:
            name = lookup.get(str(raw).strip().lower())
            if name is None:
                raise AvatarError(f"cannot omit {raw!r}: not a VRM humanoid bone (e.g. upperChest, leftToes)")
            if name in VRM_REQUIRED:
                raise AvatarError(f"cannot omit {name!r}: every VRM avatar has it (required bone)")
            if name in names:
                drop.append(name)
        bones = {b.vrm: b for b in self.bones}
        for name in [n for n in names if n in drop]:  # hierarchy order: parents merge first
            bone = bones.pop(name)
            parent = VRM_PARENT[name]
            while parent is not None and parent not in bones:
                parent = VRM_PARENT[parent]
            host = bones.get(parent) if parent is not None else None
            if host is not None and host.end == bone.joints[0]:
                chain = host.joints + bone.joints
                bones[parent] = BoneMap(host.vrm, chain, bone.end, host.align, host.direction)
        kept = tuple(bones[n] for n in names if n in bones)
        return VRMMapping(self.name, self.path, kept, self.tpose)


def available_mappings() -> list[str]:
    return sorted(p.stem[len("vrm_"):] for p in SKELETON_DIR.glob("vrm_*.yaml"))


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml") or path.exists():
        return path
    candidate = SKELETON_DIR / f"vrm_{text}.yaml"
    if not candidate.exists():
        raise AvatarError(
            f"no VRM mapping named {text!r}; expected one of {available_mappings()} "
            f"(configs/skeletons/vrm_<name>.yaml) or a YAML path"
        )
    return candidate


def load_vrm_mapping(name_or_path: str | Path) -> VRMMapping:
    """``"twh"`` -> ``configs/skeletons/vrm_twh.yaml``; any YAML path works too. Bad entries are refused
    with one line naming the file and the key path (``embody.yamlconf``: unknown keys, with the closest
    known one, and out-of-range values are errors)."""
    path = _resolve(name_or_path)
    data = read_yaml_mapping(path, AvatarError, "VRM mapping file")
    p = Problems(str(path), AvatarError)
    top = Section(p, data)
    name = top.string("name", path.stem)
    top.string("description", "")
    bones_raw = top.raw("bones")
    tpose_sec = top.section("tpose")
    top.finish()
    p.raise_if_any()
    if not isinstance(bones_raw, dict) or not bones_raw:
        raise AvatarError(f"{path}: 'bones:' must map VRM bone names to {{joints: [...], end: ...}}")
    bad = sorted(set(bones_raw) - set(VRM_BONES))
    if bad:
        hint = closest(bad[0], VRM_BONES)
        more = f" (did you mean {hint!r}?)" if hint else ""
        raise AvatarError(f"{path}: {bad} are not VRM humanoid bones{more}; expected names such as "
                          f"{VRM_BONES[:6]}")
    missing = [b for b in VRM_REQUIRED if b not in bones_raw]
    if missing:
        raise AvatarError(f"{path}: required VRM bones {missing} are not mapped")
    bones = tuple(_bone(p, bone, bones_raw[bone]) for bone in VRM_BONES if bone in bones_raw)
    tpose = _tpose(tpose_sec)
    p.raise_if_any()
    return VRMMapping(str(name or path.stem), path, tuple(b for b in bones if b is not None), tpose)


def _bone(p: Problems, name: str, raw: Any) -> BoneMap | None:
    where = f"bones.{name}"
    if isinstance(raw, str):
        raw = {"joints": [raw]}
    if not isinstance(raw, dict):
        p.add(where, "expected {joints: [...], end: JOINT|end_site, align: direction|rest}")
        return None
    sec = Section(p, raw, where)
    joints = sec.raw("joints")
    if isinstance(joints, str):
        joints = [joints]
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        sec.bad("joints", "'joints' must be a non-empty list of BVH joint names")
        joints = None
    end = sec.raw("end")
    if end is not None and not isinstance(end, str):
        sec.bad("end", f"'end' must be a BVH joint name or '{END_SITE}'")
        end = None
    align = sec.raw("align", "direction" if end else "rest")
    if align not in ALIGNS:
        sec.bad("align", f"align {align!r}; expected one of {ALIGNS}")
        align = None
    elif align == "direction" and end is None:
        sec.bad("align", "align 'direction' needs an 'end' (the joint where the next bone starts)")
        align = None
    direction = VRM_TPOSE_DIRECTION[name]
    given = sec.numbers("direction", None, length=3)
    if given is not None:
        norm = float(np.linalg.norm(given))
        if norm < 1e-9:
            sec.bad("direction", f"'direction' {given} has no direction")
        else:
            direction = np.asarray(given, dtype=np.float64) / norm
    sec.finish()
    if joints is None or align is None:
        return None
    return BoneMap(name, tuple(joints), end, align, direction)


def _tpose(sec: Section) -> dict[str, np.ndarray]:
    out = {}
    for joint in list(sec.data):
        deg = sec.numbers(str(joint), None, length=3, lo=-360.0, hi=360.0, required=True)
        if deg is not None:
            out[str(joint)] = Rotation.from_euler("xyz", deg, degrees=True).as_rotvec()
    sec.finish()
    return out


def mapping_for_skeleton(skeleton: Skeleton) -> VRMMapping:
    """The first ``configs/skeletons/vrm_*.yaml`` whose joints all exist in ``skeleton``."""
    names = set(skeleton.names)
    for name in available_mappings():
        mapping = load_vrm_mapping(name)
        if mapping.source_joints() <= names:
            return mapping
    raise AvatarError(
        f"no VRM mapping in {SKELETON_DIR} fits this skeleton (root {skeleton.names[0]!r}, "
        f"{skeleton.n_joints} joints such as {skeleton.names[1:5]}); pass one with --skeleton"
    )


# ------------------------------------------------------------------------------------------ the math
def align_rotation(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) shortest-arc rotations turning unit vectors ``u`` onto unit vectors ``v``."""
    u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("...i,...i->...", u, v)
    angle = np.arctan2(s, c)
    # Antiparallel: any axis perpendicular to u will do.
    helper = np.where(np.abs(u[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    perp = np.cross(u, helper)
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    unit = np.where((s > 1e-12)[..., None], axis / np.maximum(s, 1e-300)[..., None], perp)
    rotvec = unit * angle[..., None]
    shape = rotvec.shape[:-1]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _is_ancestor_or_self(parents: np.ndarray, a: int, b: int) -> bool:
    while b >= 0:
        if b == a:
            return True
        b = int(parents[b])
    return False


@dataclass(frozen=True)
class _Bound:
    """A mapping checked against one skeleton: joint indices and the once-only T-pose alignment."""

    mapping: VRMMapping
    start: np.ndarray  # (B,) first joint of each chain
    last: np.ndarray  # (B,) last joint of each chain (its rotation carries the twist)
    end: list[int | None]  # end joint index, -1 for the last joint's End Site, None: no end
    site: list[np.ndarray | None]  # End Site offset (m) in the last joint's frame
    parents: np.ndarray  # (B,) VRM parent index, -1 for hips
    G0: np.ndarray  # (J, 3, 3) source T-pose global rotations
    P0: np.ndarray  # (J, 3) source T-pose positions
    d0: np.ndarray  # (B, 3) source T-pose chain directions (zero where no end)
    align: np.ndarray  # (B, 3, 3) the fixed A of each bone
    offsets: np.ndarray  # (B, 3) VRM-like rig T-pose local offsets (hips: its height above the origin)
    lengths: np.ndarray  # (B,) T-pose chain lengths (0 where no end)


def _tpose_fk(skeleton: Skeleton, tpose: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    rot = np.zeros((1, skeleton.n_joints, 3))
    for joint, rv in tpose.items():
        rot[0, skeleton.index(joint)] = rv
    rest = Motion(skeleton, 30.0, skeleton.offsets[:1].copy(), rot)
    P0, G0 = forward_kinematics(rest)
    return P0[0], G0[0]


def bind(mapping: VRMMapping, skeleton: Skeleton) -> _Bound:
    """Check every joint of ``mapping`` against ``skeleton`` and compute the rest-pose alignment once."""
    where = str(mapping.path)

    def idx(bone: str, joint: str) -> int:
        if joint not in skeleton.names:
            raise AvatarError(
                f"{where}: bones.{bone}: joint {joint!r} is not in the skeleton (root {skeleton.names[0]!r},"
                f" joints such as {skeleton.names[1:5]}); is this the right mapping?"
            )
        return skeleton.index(joint)

    for joint in mapping.tpose:
        if joint not in skeleton.names:
            raise AvatarError(
                f"{where}: tpose.{joint}: joint {joint!r} is not in the skeleton (root "
                f"{skeleton.names[0]!r}, joints such as {skeleton.names[1:5]}); is this the right mapping?"
            )
    P0, G0 = _tpose_fk(skeleton, mapping.tpose)
    par = skeleton.parents
    names = mapping.bone_names
    B = len(names)
    start = np.empty(B, dtype=np.int64)
    last = np.empty(B, dtype=np.int64)
    ends: list[int | None] = []
    sites: list[np.ndarray | None] = []
    d0 = np.zeros((B, 3))
    lengths = np.zeros(B)
    align = np.repeat(np.eye(3)[None], B, axis=0)
    for b, bm in enumerate(mapping.bones):
        chain = [idx(bm.vrm, j) for j in bm.joints]
        for a, c in zip(chain, chain[1:], strict=False):
            if not _is_ancestor_or_self(par, a, c) or a == c:
                raise AvatarError(
                    f"{where}: bones.{bm.vrm}: joint {skeleton.names[c]!r} is not below "
                    f"{skeleton.names[a]!r}; list a chain's joints parent first"
                )
        start[b], last[b] = chain[0], chain[-1]
        site = None
        if bm.end is None:
            ends.append(None)
        elif bm.end == END_SITE:
            found = [o for p, o in skeleton.end_sites if p == chain[-1]]
            if not found:
                raise AvatarError(
                    f"{where}: bones.{bm.vrm}: joint {skeleton.names[chain[-1]]!r} has no End Site; "
                    f"name the end joint instead"
                )
            site = found[0]
            ends.append(-1)
        else:
            e = idx(bm.vrm, bm.end)
            if not _is_ancestor_or_self(par, chain[-1], e) or e == chain[-1]:
                raise AvatarError(
                    f"{where}: bones.{bm.vrm}: end {bm.end!r} is not below {skeleton.names[chain[-1]]!r}"
                )
            ends.append(e)
        sites.append(site)
        if ends[-1] is not None:
            tip = P0[chain[-1]] + G0[chain[-1]] @ site if site is not None else P0[ends[-1]]
            vec = tip - P0[chain[0]]
            lengths[b] = float(np.linalg.norm(vec))
            if lengths[b] < 1e-6:
                raise AvatarError(
                    f"{where}: bones.{bm.vrm}: the chain {bm.joints[0]!r} -> {bm.end!r} has zero length in "
                    f"the T-pose; end it at a joint further out"
                )
            d0[b] = vec / lengths[b]
            if bm.align == "direction":
                align[b] = align_rotation(bm.direction, d0[b])
    parents = np.full(B, -1, dtype=np.int64)
    for b, name in enumerate(names):
        p = VRM_PARENT[name]
        while p is not None and p not in names:
            p = VRM_PARENT[p]
        if p is None:
            if name != "hips":
                raise AvatarError(f"{where}: bones.{name}: its VRM parents are not mapped")
            continue
        parents[b] = names.index(p)
        if not _is_ancestor_or_self(par, int(start[parents[b]]), int(start[b])):
            raise AvatarError(
                f"{where}: bones.{name}: joint {skeleton.names[start[b]]!r} is not below its VRM parent "
                f"{p}'s joint {skeleton.names[start[parents[b]]]!r}"
            )
    offsets = np.empty((B, 3))
    for b in range(B):
        p = parents[b]
        if p < 0:
            offsets[b] = P0[start[b]]
        else:
            # The rig bone p is the source bone straightened by A_p: carry the child's attachment along.
            offsets[b] = align[p].T @ (P0[start[b]] - P0[start[p]])
    return _Bound(mapping, start, last, ends, sites, parents, G0, P0, d0, align, offsets, lengths)


@dataclass(frozen=True)
class VRMAnimation:
    """A motion as VRM bone rotations, in the BVH frame (right-handed, Y up, facing +Z, left = +X).

    ``local_quats[t, b]`` (x, y, z, w): bone b's rotation relative to its VRM T-pose, in its VRM
    parent's frame (hips: in the world frame). ``hips_position`` (T, 3) metres: the hips in the world.
    ``offsets`` (B, 3): the T-pose local position of each bone in a VRM-like rig of the source's size
    (hips: its T-pose position); ``tpose_directions`` (B, 3): that rig's T-pose bone directions.
    """

    bones: list[str]
    parents: np.ndarray
    fps: float
    local_quats: np.ndarray
    world_rotations: np.ndarray  # (T, B, 3, 3)
    hips_position: np.ndarray
    hips_rest: np.ndarray  # (3,) T-pose hips position
    offsets: np.ndarray
    tpose_directions: np.ndarray
    lengths: np.ndarray
    mapping: VRMMapping

    @property
    def n_frames(self) -> int:
        return int(self.local_quats.shape[0])

    def index(self, bone: str) -> int:
        return self.bones.index(bone)


def retarget_vrm(motion: Motion, mapping: VRMMapping | str | Path | None = None) -> VRMAnimation:
    """VRM bone rotations for every frame of ``motion`` (mapping: a ``VRMMapping``, a name, a path, or
    None to pick the ``vrm_*.yaml`` that fits the skeleton)."""
    if mapping is None:
        mapping = mapping_for_skeleton(motion.skeleton)
    elif not isinstance(mapping, VRMMapping):
        mapping = load_vrm_mapping(mapping)
    if motion.n_frames == 0:
        raise AvatarError("motion has no frames; nothing to stream to the avatar")
    bound = bind(mapping, motion.skeleton)
    P, G = forward_kinematics(motion)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(G))):
        bad = int(np.nonzero(~np.isfinite(P).all(axis=(1, 2)) | ~np.isfinite(G).all(axis=(1, 2, 3)))[0][0])
        raise AvatarError(f"motion frame {bad}: non-finite joint positions or rotations")
    T, B = motion.n_frames, len(mapping.bones)
    W = np.empty((T, B, 3, 3))
    for b in range(B):
        k, s = int(bound.last[b]), int(bound.start[b])
        Q = G[:, k] @ bound.G0[k].T
        e = bound.end[b]
        if e is None:
            W[:, b] = Q
            continue
        tip = P[:, k] + G[:, k] @ bound.site[b] if e == -1 else P[:, e]
        d = _unit(tip - P[:, s])
        C = align_rotation(Q @ bound.d0[b], d)
        W[:, b] = C @ Q @ bound.align[b]
    local = np.empty_like(W)
    for b in range(B):
        p = bound.parents[b]
        local[:, b] = W[:, b] if p < 0 else np.swapaxes(W[:, p], -1, -2) @ W[:, b]
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat().reshape(T, B, 4)
    # Keep each bone's quaternion on one hemisphere over time, so receivers that interpolate don't flip.
    # Frame t's sign is frame t-1's times the sign of their dot product: a running product.
    if T > 1:
        step = np.where(np.einsum("tbi,tbi->tb", quats[1:], quats[:-1]) < 0, -1.0, 1.0)
        quats[1:] *= np.cumprod(step, axis=0)[..., None]
    hips = int(bound.start[0])
    tpose_dirs = np.einsum("bji,bj->bi", bound.align, bound.d0)  # A^T d0: the rig's T-pose direction
    return VRMAnimation(
        bones=mapping.bone_names,
        parents=bound.parents,
        fps=motion.fps,
        local_quats=quats,
        world_rotations=W,
        hips_position=P[:, hips].copy(),
        hips_rest=bound.P0[hips].copy(),
        offsets=bound.offsets,
        tpose_directions=tpose_dirs,
        lengths=bound.lengths,
        mapping=mapping,
    )


def rig_forward_kinematics(
    parents: np.ndarray, offsets: np.ndarray, local_quats: np.ndarray, hips_position: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FK of a VRM-like rig: (T, B, 3) positions and (T, B, 3, 3) world rotations.

    Works in either handedness as long as offsets, quaternions and positions are all in the same one
    (it is how a receiver poses its avatar from ``/VMC/Ext/Bone/Pos``).
    """
    T, B = local_quats.shape[:2]
    R = Rotation.from_quat(local_quats.reshape(-1, 4)).as_matrix().reshape(T, B, 3, 3)
    Wr = np.empty_like(R)
    pos = np.empty((T, B, 3))
    for b in range(B):
        p = parents[b]
        if p < 0:
            Wr[:, b] = R[:, b]
            pos[:, b] = hips_position
        else:
            Wr[:, b] = Wr[:, p] @ R[:, b]
            pos[:, b] = pos[:, p] + Wr[:, p] @ offsets[b]
    return pos, Wr
