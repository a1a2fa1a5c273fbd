"""``embody evaluate GENERATED_DIR REFERENCE_DIR``: objective metrics of generated gesture motion.

Both folders hold BVH files on the GENEA 2023 / TWH skeleton (a GENEA split folder works too: its
``main-agent/bvh`` is used). For every file the 56 FGD joints' positions are computed by forward
kinematics (metres, 30 fps), and

- FGD: Fréchet distance of 30-frame windows (stride 15), in the latent space of the FGD autoencoder
  (``--fgd-checkpoint``, from ``embody train fgd``) and in the raw (flattened, z-normalised) space;
  without a checkpoint only the raw distance is reported, normalised with the reference's statistics;
- beat consistency of each set against its speech (a WAV with the BVH's stem, looked for in
  ``--audio-dir``, next to the BVH, in the GENEA ``main-agent/wav`` folder, and for generated files
  also in the reference folder, since generated takes carry the names of the takes they re-enact);
- mean acceleration and jerk of the joints (m/s^2, m/s^3) of each set;
- Hellinger distance between the joint-speed histograms of the two sets;
- diversity (mean pairwise distance of window features) of each set.

torch is imported only when a checkpoint is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from embody.data import metrics as M
from embody.errors import EmbodyError

ARM_JOINTS = ("b_l_forearm", "b_r_forearm", "b_l_wrist", "b_r_wrist")


class EvaluationError(EmbodyError, ValueError):
    """Folders that cannot be evaluated (exit 2); names the folder or file."""


@dataclass
class MotionSet:
    root: Path
    files: list[Path]
    positions: list[np.ndarray]  # (T, 56, 3) metres, 30 fps
    audio: list[Path | None]


def _bvh_files(root: Path) -> list[Path]:
    if not root.is_dir():
        raise EvaluationError(f"{root}: folder not found")
    genea = root / "main-agent" / "bvh"
    files = sorted(genea.glob("*.bvh")) if genea.is_dir() else sorted(root.rglob("*.bvh"))
    if not files:
        raise EvaluationError(f"{root}: no BVH files (expected *.bvh or a GENEA split with main-agent/bvh/)")
    return files


def _find_audio(bvh: Path, root: Path, extra: list[Path]) -> Path | None:
    stem = bvh.stem
    candidates = [d / f"{stem}.wav" for d in extra]
    candidates += [bvh.with_suffix(".wav"), root / "main-agent" / "wav" / f"{stem}.wav", root / f"{stem}.wav"]
    if bvh.parent.name == "bvh":
        candidates.append(bvh.parent.parent / "wav" / f"{stem}.wav")
    return next((c for c in candidates if c.is_file()), None)


def _positions(path: Path) -> np.ndarray:
    from embody.gesture.fgd import FGDError, fgd_positions
    from embody.motion import read_bvh

    try:
        pos = fgd_positions(read_bvh(path))
    except FGDError as exc:
        raise EvaluationError(f"{path}: {exc}") from None
    return pos.reshape(pos.shape[0], -1, 3)


def load_set(root: str | Path, audio_dirs: list[Path] | None = None) -> MotionSet:
    """Read every BVH of a folder and compute the 56 FGD joints' positions (metres, 30 fps)."""
    root = Path(root)
    files = _bvh_files(root)
    extra = [Path(d) for d in audio_dirs or []]
    return MotionSet(
        root, files, [_positions(f) for f in files], [_find_audio(f, root, extra) for f in files]
    )


def _windows(s: MotionSet, length: int, stride: int) -> np.ndarray:
    parts = [M.windows(p.reshape(p.shape[0], -1), length, stride) for p in s.positions]
    return np.concatenate(parts, axis=0) if parts else np.zeros((0, length, 168))


def _kinematics(s: MotionSet) -> tuple[float, float]:
    acc, jerk, weight = 0.0, 0.0, 0
    for p in s.positions:
        if p.shape[0] < 4:
            continue
        a, j = M.acceleration_jerk(p, 30.0)
        n = p.shape[0] - 3
        acc, jerk, weight = acc + a * n, jerk + j * n, weight + n
    if weight == 0:
        return math.nan, math.nan
    return acc / weight, jerk / weight


def _beats(s: MotionSet) -> tuple[float, int]:
    import soundfile as sf

    from embody.gesture.fgd import FGD_JOINTS

    arm = [FGD_JOINTS.index(j) for j in ARM_JOINTS]
    values = []
    for p, wav in zip(s.positions, s.audio, strict=True):
        if wav is None:
            continue
        try:
            x, sr = sf.read(str(wav), dtype="float64", always_2d=False)
        except RuntimeError as exc:
            raise EvaluationError(f"{wav}: not a readable WAV file ({exc})") from None
        n = min(len(x), int(round(p.shape[0] / 30.0 * sr)))
        bc = M.beat_consistency(M.motion_beats(p[:, arm], 30.0), M.audio_onsets(x[:n], sr))
        if not math.isnan(bc):
            values.append(bc)
    return (float(np.mean(values)) if values else math.nan), len(values)


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    return x


def evaluate_dirs(
    generated: str | Path,
    reference: str | Path,
    fgd_checkpoint: str | Path | None = None,
    audio_dir: str | Path | None = None,
) -> dict:
    """All metrics of ``generated`` against ``reference``; a JSON-ready dict (undefined values None)."""
    audio = [Path(audio_dir)] if audio_dir else []
    if audio_dir and not Path(audio_dir).is_dir():
        raise EvaluationError(f"{audio_dir}: --audio-dir folder not found")
    _bvh_files(Path(generated))  # report a missing or empty generated folder before reading anything
    ref = load_set(reference, audio)
    # Generated takes are usually named after the reference takes whose speech drove them.
    gen = load_set(generated, audio + [ref.root / "main-agent" / "wav", ref.root])
    encoder = None
    length, stride = M.WINDOW, M.STRIDE
    if fgd_checkpoint is not None:
        from embody.gesture.fgd import load_fgd

        encoder = load_fgd(fgd_checkpoint)
        length, stride = encoder.n_frames, encoder.stride
    wg, wr = _windows(gen, length, stride), _windows(ref, length, stride)
    for s, w in ((gen, wg), (ref, wr)):
        if len(w) < 2:
            raise EvaluationError(
                f"{s.root}: {len(w)} window(s) of {length} frames in {len(s.files)} file(s); "
                "FGD needs at least 2 (longer or more takes)"
            )
    notes = []
    if encoder is not None:
        ng, nr = encoder.normalise(wg), encoder.normalise(wr)
        zg, zr = encoder.encode(wg), encoder.encode(wr)
        fgd_latent = M.frechet_distance(zg, zr)
        div_space, fg, fr = "latent", zg, zr
    else:
        flat = wr.reshape(-1, wr.shape[2])
        mean, std = flat.mean(0), np.maximum(flat.std(0), 1e-3)
        ng, nr = (wg - mean) / std, (wr - mean) / std
        fgd_latent = math.nan
        div_space, fg, fr = "raw", ng.reshape(len(ng), -1), nr.reshape(len(nr), -1)
        notes.append("no --fgd-checkpoint: latent FGD not computed; raw FGD uses the reference's mean/std")
    fgd_raw = M.frechet_distance(ng.reshape(len(ng), -1), nr.reshape(len(nr), -1))
    acc_g, jerk_g = _kinematics(gen)
    acc_r, jerk_r = _kinematics(ref)
    vh = M.velocity_hellinger(
        [M.speeds(p, 30.0) for p in gen.positions], [M.speeds(p, 30.0) for p in ref.positions]
    )
    bc_g, n_g = _beats(gen)
    bc_r, n_r = _beats(ref)
    if n_g == 0:
        notes.append("no speech WAV found for the generated files: beat consistency not computed")
    report = {
        "generated": {
            "dir": str(gen.root),
            "files": len(gen.files),
            "frames": int(sum(len(p) for p in gen.positions)),
            "windows": len(wg),
        },
        "reference": {
            "dir": str(ref.root),
            "files": len(ref.files),
            "frames": int(sum(len(p) for p in ref.positions)),
            "windows": len(wr),
        },
        "window": {"frames": length, "stride": stride, "joints": 56},
        "fgd_checkpoint": str(fgd_checkpoint) if fgd_checkpoint else None,
        "metrics": {
            "fgd_latent": fgd_latent,
            "fgd_raw": fgd_raw,
            "beat_consistency": {
                "generated": bc_g,
                "reference": bc_r,
                "files_generated": n_g,
                "files_reference": n_r,
            },
            "acceleration": {"generated": acc_g, "reference": acc_r},
            "jerk": {"generated": jerk_g, "reference": jerk_r},
            "velocity_hellinger": vh,
            "diversity": {"generated": M.diversity(fg), "reference": M.diversity(fr), "space": div_space},
        },
        "notes": notes,
    }
    return _clean(report)


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(report: dict) -> str:
    """A plain-text table of :func:`evaluate_dirs`'s report."""
    m = report["metrics"]
    g, r = report["generated"], report["reference"]
    rows = [
        ("metric", "generated", "reference", "note"),
        ("files / windows", f"{g['files']} / {g['windows']}", f"{r['files']} / {r['windows']}", ""),
        ("FGD latent", _fmt(m["fgd_latent"]), "", "lower is better (0 = same distribution)"),
        ("FGD raw", _fmt(m["fgd_raw"]), "", "lower is better"),
        (
            "beat consistency",
            _fmt(m["beat_consistency"]["generated"]),
            _fmt(m["beat_consistency"]["reference"]),
            f"files with speech: {m['beat_consistency']['files_generated']} / "
            f"{m['beat_consistency']['files_reference']}",
        ),
        (
            "acceleration m/s^2",
            _fmt(m["acceleration"]["generated"]),
            _fmt(m["acceleration"]["reference"]),
            "",
        ),
        ("jerk m/s^3", _fmt(m["jerk"]["generated"]), _fmt(m["jerk"]["reference"]), ""),
        ("velocity Hellinger", _fmt(m["velocity_hellinger"]), "", "0 identical .. 1 disjoint"),
        (
            "diversity",
            _fmt(m["diversity"]["generated"]),
            _fmt(m["diversity"]["reference"]),
            f"{m['diversity']['space']} space",
        ),
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines += [f"note: {n}" for n in report.get("notes", [])]
    return "\n".join(lines)
