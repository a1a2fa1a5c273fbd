"""Human targets per frame, in the robot's frame-body coordinates (vectorised over all frames).

For each term of the mapping: ``reach`` -> the vector from ``a`` to ``b`` divided by the human's own
chain length (so a small robot makes the same gesture at its own scale); ``direction`` -> its unit
vector; ``orientation`` -> the bone's rotation relative to its frame bone (identity at rest), carried
into robot axes and applied to the robot body's zero-pose orientation in its frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.calibration import HumanCalibration, body_basis, calibrate_human, human_to_robot
from retarget.errors import RetargetError
from retarget.mapping import RetargetMapping, SkeletonMap
from retarget.solver import Solver


@dataclass
class HumanSide:
    """The resolved human side: joint indices of every semantic bone used, calibration, map to robot."""

    index: dict[str, int]
    calibration: HumanCalibration
    M: np.ndarray
    lengths: dict[str, float]


def frame_bone(spec: str) -> str:
    """The bone a human frame spec names: ``chest`` or ``heading:chest`` -> ``chest``."""
    return spec.split(":", 1)[1] if spec.startswith("heading:") else spec


def frame_rotations(spec: str, human: HumanSide, rotations: np.ndarray) -> np.ndarray:
    """(T, 3, 3) global rotation of a human frame (identity at rest).

    ``BONE``: that bone's global rotation. ``heading:BONE``: only the bone's turn about the rest pose's
    up axis (its forward axis projected on the horizontal), so neither root turns nor a lean of the
    upper body reach the arms -- the frame for robots that cannot lean.
    """
    R = rotations[:, human.index[frame_bone(spec)]]
    if not spec.startswith("heading:"):
        return R
    B = human.calibration.basis
    fwd0, up = B[:, 0], B[:, 2]
    f = R @ fwd0
    f = f - (f @ up)[:, None] * up
    n = np.linalg.norm(f, axis=1)
    f = np.where(n[:, None] > 1e-6, f / np.maximum(n, 1e-12)[:, None], fwd0)  # facing straight up/down
    left = np.cross(up, f)
    Bt = np.stack([f, left, np.broadcast_to(up, f.shape)], axis=2)  # (T, 3, 3) columns
    return Bt @ B.T


def prepare_human(mapping: RetargetMapping, skmap: SkeletonMap, joint_names: list[str],
                  rest_positions: np.ndarray, solver: Solver, source: str) -> HumanSide:
    frames = [frame_bone(mapping.human_frame or skmap.frame)]
    frames += [frame_bone(t.human_frame) for t in mapping.terms if t.human_frame]
    needed = list(dict.fromkeys([*mapping.human_names(), *frames, "l_shoulder", "r_shoulder"]))
    index = skmap.resolve(list(joint_names), needed, source)
    cal = calibrate_human(rest_positions, skmap.up, index["l_shoulder"], index["r_shoulder"])
    robot_basis = body_basis(mapping.frame_forward, mapping.frame_up, "forward")
    M = human_to_robot(cal.basis, robot_basis)
    lengths = {}
    for t in mapping.terms:
        if t.kind != "orientation":
            lengths[t.name] = cal.chain_length([index[p] for p in t.chain])
            if lengths[t.name] < 1e-6:
                raise RetargetError(f"{source}: human bones {t.chain} coincide in the rest pose")
    return HumanSide(index, cal, M, lengths)


def human_targets(mapping: RetargetMapping, skmap: SkeletonMap, human: HumanSide, solver: Solver,
                  positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(T, n_terms, 3, 3) targets: ``[t, k, 0]`` the vector of a reach/direction term, ``[t, k]`` the
    rotation (robot frame coordinates) of an orientation term -- the layout ``Solver`` takes."""
    T = positions.shape[0]
    out = np.zeros((T, len(mapping.terms), 3, 3))
    M = human.M
    zero_rel = {o.row: o.zero_rel for o in solver.orient}
    cache: dict[str, np.ndarray] = {}
    for k, t in enumerate(mapping.terms):
        fspec = t.human_frame or mapping.human_frame or skmap.frame
        if fspec not in cache:
            cache[fspec] = frame_rotations(fspec, human, rotations)
        Rf = cache[fspec]
        if t.kind == "orientation":
            Rb = rotations[:, human.index[t.human]]
            rel = np.einsum("tji,tjk->tik", Rf, Rb)  # Rf^T Rb
            out[:, k] = (M @ rel @ M.T) @ zero_rel[k]
            continue
        v = positions[:, human.index[t.b]] - positions[:, human.index[t.a]]
        w = np.einsum("tji,tj->ti", Rf, v) @ M.T  # M Rf^T v
        if t.kind == "reach":
            out[:, k, 0] = w / human.lengths[t.name]
        else:
            out[:, k, 0] = w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-9)
    return out
