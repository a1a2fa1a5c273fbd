"""Small hand-written BVH texts shared by the motion tests (our own, not third-party data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# A 5-joint arm: root with 6 channels (ZXY), mixed rotation orders, an End Site, centimetres.
HIERARCHY = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 90.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0.0 20.0 0.0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0.0 50.0 0.0
\t\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0.0 15.0 0.0
\t\t\t}
\t\t}
\t\tJOINT LeftArm
\t\t{
\t\t\tOFFSET 15.0 40.0 0.0
\t\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\t\tJOINT LeftHand
\t\t\t{
\t\t\t\tOFFSET 55.0 0.0 0.0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 10.0 0.0 0.0
\t\t\t\t}
\t\t\t}
\t\t}
\t}
}
"""
N_CHANNELS = 6 + 3 * 4
NAMES = ["Hips", "Spine", "Head", "LeftArm", "LeftHand"]


def frames(n: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    data = rng.uniform(-170.0, 170.0, size=(n, N_CHANNELS))
    data[:, :3] = rng.uniform(-50.0, 50.0, size=(n, 3)) + [0.0, 90.0, 0.0]
    return data


def bvh_text(data: np.ndarray | None = None, fps: float = 30.0, hierarchy: str = HIERARCHY) -> str:
    data = frames() if data is None else data
    rows = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in data)
    return f"{hierarchy}MOTION\nFrames: {len(data)}\nFrame Time: {1.0 / fps:.6f}\n{rows}\n"


def write(path: Path, text: str, newline: str = "\n") -> Path:
    path.write_bytes(text.replace("\n", newline).encode())
    return path


def test_sample_text_is_consistent():
    text = bvh_text(frames(3))
    assert text.count("CHANNELS") == len(NAMES)
    assert sum(int(ln.split()[1]) for ln in text.splitlines() if "CHANNELS" in ln) == N_CHANNELS
    assert len(text.splitlines()[-1].split()) == N_CHANNELS
