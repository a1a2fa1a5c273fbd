"""Builds a small GENEA 2023-layout folder in a test's tmp_path (never in the repository).

Takes are cut from the third-party samples in ``../shared/data`` when present (TWH BVH, real GENEA word
timings, real speech), otherwise generated. Every WAV gets a planted DC offset and an anonymised
(exactly zero) stretch, so the cleaning can be checked numerically against the raw file.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf
from conftest import SHARED_DATA

FPS = 30.0


@dataclass
class Layout:
    root: Path
    stems: dict[str, list[str]] = field(default_factory=dict)  # split -> main-agent stems
    pop: tuple[str, int] | None = None  # (take stem, frame) of the planted wrist pop
    zero_spans: dict[str, tuple[int, int]] = field(default_factory=dict)  # wav stem -> samples


def _shared(*parts: str) -> Path | None:
    p = SHARED_DATA.joinpath(*parts)
    return p if p.exists() else None


def _audio(kind: int, seconds: float, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    src = _shared("speech", "tts_24k.wav" if kind == 0 else "beat_16k_62s.wav")
    if src is not None:
        x, sr = sf.read(src, dtype="float64", always_2d=False)
        x = x[: int(seconds * sr)]
        if len(x) == int(seconds * sr):
            return x, sr
    sr = 16000
    n = int(seconds * sr)
    t = np.arange(n) / sr
    env = (np.sin(2 * np.pi * 3.1 * t + kind) > 0).astype(float)
    return 0.2 * env * np.sin(2 * np.pi * (180 + 40 * kind) * t) + 0.02 * rng.normal(size=n), sr


def _words(kind: int, seconds: float, rng: np.random.Generator) -> list[tuple[float, float, str]]:
    take = "000" if kind == 0 else "009"
    src = _shared("genea2023", f"trn_2023_v0_{take}_main-agent.tsv")
    out: list[tuple[float, float, str]] = []
    if src is not None:
        for line in src.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 3 and float(parts[1]) < seconds - 0.3:
                out.append((float(parts[0]), float(parts[1]), parts[2]))
        if len(out) >= 2:
            return out
    t = 0.3 + 0.4 * kind
    words = ["so", "we", "went", "there", "and", "it", "was", "big"]
    out = []
    while t < seconds - 0.6:
        d = float(rng.uniform(0.15, 0.4))
        out.append((round(t, 2), round(t + d, 2), words[len(out) % len(words)]))
        t += d + float(rng.uniform(0.05, 0.5))
    return out


@functools.cache
def _read_sample(path: Path):
    from embody.motion import read_bvh

    return read_bvh(path)


def sample_motion(kind: int, n_frames: int):
    """A TWH-skeleton take: cut from the shared TWH samples, else generated on embody's own skeleton."""
    src = _shared("genea2023", "twh_sample1.bvh" if kind == 0 else "twh_sample2.bvh")
    if src is not None:
        return _read_sample(src).slice(0, n_frames).copy()
    from embody.data.synthetic_skeleton import skeleton
    from embody.motion import Motion

    sk = skeleton()
    t = np.arange(n_frames) / FPS
    rot = np.zeros((n_frames, sk.n_joints, 3))
    rng = np.random.default_rng(kind)
    for name in ("b_l_arm", "b_r_arm", "b_l_forearm", "b_r_forearm", "b_spine2", "b_head", "b_l_wrist"):
        j = sk.index(name)
        for axis in range(3):
            f, ph = rng.uniform(0.2, 0.8), rng.uniform(0, 2 * np.pi)
            rot[:, j, axis] = 0.2 * np.sin(2 * np.pi * f * t + ph)
    root = np.zeros((n_frames, 3))
    root[:, 0] = 0.02 * np.sin(0.4 * t + kind)
    return Motion(sk, FPS, root, rot)


def _write_tsv(path: Path, words) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{s}\t{e}\t{w}\n" for s, e, w in words))


def build_genea(
    root: Path,
    *,
    n_takes: int = 2,
    seconds: float = 4.0,
    splits: tuple[str, ...] = ("trn", "val", "tst"),
    pop_frame: int | None = 60,
    pop_role: str = "main-agent",
    empty_transcript: bool = True,
) -> Layout:
    """Write ``root/{split}/{role}/{bvh,wav,tsv}`` + metadata.csv for ``n_takes`` takes per split.

    The first trn take's ``pop_role`` (main-agent or interloctr) gets a left-wrist pop at ``pop_frame``;
    when ``empty_transcript``,
    the last trn take's interlocutor has an empty TSV (like trn_2023_v0_181_interloctr).
    """
    from embody.motion import write_bvh

    rng = np.random.default_rng(7)
    layout = Layout(root=Path(root))
    n_frames = int(seconds * FPS)
    for split in splits:
        rows = ["prefix,main-agent_id,main-agent_has_fingers,interloctr_id,interloctr_has_fingers"]
        layout.stems[split] = []
        for i in range(n_takes):
            prefix = f"{split}_2023_v0_{i:03d}"
            rows.append(f"{prefix},{10 + i:02d},fingers_incl,{20 + i:02d},fingers_excl")
            for k, role in enumerate(("main-agent", "interloctr")):
                stem = f"{prefix}_{role}"
                base = root / split / role
                kind = (k + i) % 2
                x, sr = _audio(kind, seconds, rng)
                x = x + 0.03 * (1 + k)  # planted DC offset
                z0 = int((0.25 + 0.1 * i) * len(x))
                z1 = z0 + int(0.25 * sr)
                x[z0:z1] = 0.0  # anonymised stretch
                layout.zero_spans[stem] = (z0, z1)
                (base / "wav").mkdir(parents=True, exist_ok=True)
                sf.write(base / "wav" / f"{stem}.wav", x, sr, subtype="PCM_16")
                empty = empty_transcript and split == "trn" and i == n_takes - 1 and k == 1
                _write_tsv(base / "tsv" / f"{stem}.tsv", [] if empty else _words(kind, seconds, rng))
                if split == "tst" and role == "main-agent":
                    continue
                m = sample_motion(kind, n_frames)
                if pop_frame is not None and split == "trn" and i == 0 and role == pop_role:
                    j = m.skeleton.index("b_l_forearm")
                    m = m.copy()
                    m.rotations[pop_frame, j] += np.array([0.0, 0.0, 0.7])
                    m.euler_hint = None
                    layout.pop = (stem, pop_frame)
                (base / "bvh").mkdir(parents=True, exist_ok=True)
                write_bvh(m, base / "bvh" / f"{stem}.bvh")
            layout.stems[split].append(f"{prefix}_main-agent")
        (root / split).mkdir(parents=True, exist_ok=True)
        (root / split / "metadata.csv").write_text("\n".join(rows) + "\n")
    return layout
