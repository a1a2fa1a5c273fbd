"""Calibration between the human rest pose and the robot zero pose, and the body frame both share.

The human side: with every rotation zero (the rest pose, a T-pose for TWH) the skeleton file says which
world axis is up, and the shoulders say where the body's left is; forward = left x up. These axes,
carried along by the frame bone's global rotation (identity at rest), make the human body frame.
The robot side: its YAML names the frame body and its forward and up axes in that body's coordinates.
``M`` maps a vector from human frame-bone coordinates into robot frame-body coordinates, so the same
gesture is compared in the same body-fixed axes on both sides; root turns and walking never reach it.
Lengths are measured on each side's own rest/zero pose, so reach is matched as a fraction of arm length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.errors import RetargetError


def body_basis(forward_or_left: np.ndarray, up: np.ndarray, given: str) -> np.ndarray:
    """(3, 3) columns forward, left, up (right-handed, forward = left x up), orthonormalised on ``up``."""
    up = up / np.linalg.norm(up)
    v = forward_or_left - (forward_or_left @ up) * up
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise RetargetError(f"calibration: the {given} direction is parallel to up; cannot make a body frame")
    v = v / n
    if given == "left":
        left, forward = v, np.cross(v, up)
    else:
        forward, left = v, np.cross(up, v)
    return np.column_stack([forward, left, up])


@dataclass(frozen=True)
class HumanCalibration:
    basis: np.ndarray  # (3, 3) forward, left, up columns in the frame bone's rest coordinates (= world)
    rest_positions: np.ndarray  # (J, 3) metres

    def chain_length(self, idx: list[int]) -> float:
        p = self.rest_positions[idx]
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def calibrate_human(rest_positions: np.ndarray, up: np.ndarray, l_shoulder: int,
                    r_shoulder: int) -> HumanCalibration:
    left = rest_positions[l_shoulder] - rest_positions[r_shoulder]
    if np.linalg.norm(left) < 1e-6:
        raise RetargetError("calibration: the rest pose's shoulders coincide; cannot tell the body's left")
    return HumanCalibration(body_basis(left, up, "left"), np.asarray(rest_positions, dtype=np.float64))


def human_to_robot(human_basis: np.ndarray, robot_basis: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking human frame-bone coordinates to robot frame-body coordinates."""
    return robot_basis @ human_basis.T
