"""``embody evaluate OUT REFERENCE --checkpoint C --guidance 0,0.5,1,...``: metrics against guidance scale.

Why: the paper names classifier-free guidance but gives no scale, so ``diffusion.guidance_scale`` is
the project's choice (docs/model.md). A lab picks it on its own validation set: the same speech (every
take of REFERENCE with a WAV and a transcript, and its interlocutor when present) is sampled at each
scale with the same seed, and each set of samples is scored by :func:`embody.data.evaluate.evaluate_dirs`
against the reference motion. Speech features are computed once per take and reused for every scale.

Writes under OUT: ``guidance_<scale>/<take>.bvh`` (named after the reference takes, so beat consistency
finds their speech), ``sweep.json`` (every scale's full report), ``sweep.md`` (the table) and
``sweep.png`` (FGD, beat consistency, jerk and diversity against the scale, the reference dashed).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from embody.data.evaluate import EvaluationError, evaluate_dirs
from embody.errors import UsageError


@dataclass(frozen=True)
class SweepClip:
    name: str  # the reference take's BVH stem, e.g. val_2023_v0_000_main-agent
    wav: Path
    tsv: Path
    interlocutor_wav: Path | None
    interlocutor_tsv: Path | None


def parse_scales(text: str) -> list[float]:
    """``"0,0.5,1"`` -> [0.0, 0.5, 1.0]; distinct finite scales >= 0, in the order given."""
    out: list[float] = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise UsageError(f"--guidance {text!r}: {part.strip()!r} is not a number") from None
        if not math.isfinite(v) or v < 0:
            raise UsageError(f"--guidance {text!r}: scales must be finite and >= 0, got {part.strip()}")
        if v in out:
            raise UsageError(f"--guidance {text!r}: scale {v:g} given twice")
        out.append(v)
    return out


def sweep_clips(reference: Path) -> list[SweepClip]:
    """The takes of a GENEA-layout split folder that have motion, speech and word timings."""
    ma = reference / "main-agent"
    if not (ma / "bvh").is_dir():
        raise EvaluationError(
            f"{reference}: a guidance sweep needs a GENEA split folder (main-agent/bvh, wav, tsv)"
        )
    clips = []
    for bvh in sorted((ma / "bvh").glob("*.bvh")):
        wav, tsv = ma / "wav" / f"{bvh.stem}.wav", ma / "tsv" / f"{bvh.stem}.tsv"
        if not (wav.is_file() and tsv.is_file()):
            continue
        other = bvh.stem.removesuffix("main-agent") + "interloctr"
        iw = reference / "interloctr" / "wav" / f"{other}.wav"
        it = reference / "interloctr" / "tsv" / f"{other}.tsv"
        has_other = iw.is_file() and it.is_file()
        clips.append(SweepClip(bvh.stem, wav, tsv, iw if has_other else None, it if has_other else None))
    if not clips:
        raise EvaluationError(f"{reference}: no take with main-agent bvh, wav and tsv of the same name")
    return clips


def _folder(scale: float) -> str:
    return f"guidance_{scale:g}"


def guidance_sweep(
    generator,
    reference: str | Path,
    out: str | Path,
    scales: list[float],
    *,
    seed: int = 0,
    fgd_checkpoint: str | Path | None = None,
    progress: bool = True,
) -> dict:
    """Sample every clip at every scale, evaluate each scale; returns the sweep report (also written)."""
    from tqdm import tqdm

    from embody.motion import write_bvh

    reference, out = Path(reference), Path(out)
    clips = sweep_clips(reference)
    out.mkdir(parents=True, exist_ok=True)
    speech = {}
    total = len(clips) * (len(scales) + 1)
    with tqdm(total=total, desc="guidance sweep", unit="sample", disable=not progress) as bar:
        for clip in clips:
            speech[clip.name] = generator.speech(
                clip.wav, clip.tsv, clip.interlocutor_wav, clip.interlocutor_tsv
            )
            bar.update(1)
        for scale in scales:
            folder = out / _folder(scale)
            folder.mkdir(exist_ok=True)
            for clip in clips:
                main, other = speech[clip.name]
                sample = generator.sample(main, other, seed=seed, guidance_scale=scale)
                write_bvh(generator.to_motion(sample), folder / f"{clip.name}.bvh")
                bar.update(1)
    rows, reports = [], {}
    for scale in scales:
        rep = evaluate_dirs(out / _folder(scale), reference, fgd_checkpoint=fgd_checkpoint)
        reports[f"{scale:g}"] = rep
        m = rep["metrics"]
        rows.append(
            {
                "scale": scale,
                "fgd": m["fgd_latent"] if fgd_checkpoint else m["fgd_raw"],
                "beat_consistency": m["beat_consistency"]["generated"],
                "jerk": m["jerk"]["generated"],
                "diversity": m["diversity"]["generated"],
            }
        )
    first = next(iter(reports.values()))["metrics"]
    ref = {
        "beat_consistency": first["beat_consistency"]["reference"],
        "jerk": first["jerk"]["reference"],
        "diversity": first["diversity"]["reference"],
    }
    result = {
        "reference_dir": str(reference),
        "clips": len(clips),
        "seed": seed,
        "fgd": "latent" if fgd_checkpoint else "raw",
        "rows": rows,
        "reference": ref,
        "reports": reports,
    }
    (out / "sweep.json").write_text(json.dumps(result, indent=1, allow_nan=False) + "\n")
    (out / "sweep.md").write_text(format_sweep(result) + "\n")
    plot_sweep(result, out / "sweep.png")
    return result


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def format_sweep(result: dict) -> str:
    """The sweep as a Markdown table (one row per scale, then the reference)."""
    fgd = f"FGD ({result['fgd']})"
    lines = [
        f"| guidance scale | {fgd} | beat consistency | jerk (m/s³) | diversity |",
        "|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['scale']:g} | {_f(r['fgd'])} | {_f(r['beat_consistency'])} | {_f(r['jerk'])} "
            f"| {_f(r['diversity'])} |"
        )
    ref = result["reference"]
    lines.append(
        f"| reference | 0 | {_f(ref['beat_consistency'])} | {_f(ref['jerk'])} | {_f(ref['diversity'])} |"
    )
    return "\n".join(lines)


def plot_sweep(result: dict, path: str | Path) -> Path:
    """Four panels against the guidance scale; the reference motion's value dashed where it has one."""
    from matplotlib.figure import Figure

    scales = [r["scale"] for r in result["rows"]]
    panels = [
        ("fgd", f"FGD ({result['fgd']}), lower is better"),
        ("beat_consistency", "beat consistency"),
        ("jerk", "jerk (m/s³)"),
        ("diversity", "diversity"),
    ]
    fig = Figure(figsize=(9, 6), dpi=100)
    axes = fig.subplots(2, 2).ravel()
    for ax, (key, title) in zip(axes, panels, strict=True):
        ys = [math.nan if r[key] is None else r[key] for r in result["rows"]]
        ax.plot(scales, ys, "o-", color="#1f4e9a", label="generated")
        ref = result["reference"].get(key)
        if ref is not None:
            ax.axhline(ref, color="#555", ls="--", lw=1, label="reference motion")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("guidance scale")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, frameon=False)
    name = Path(result["reference_dir"]).name
    fig.suptitle(f"guidance sweep: {result['clips']} take(s) of {name}, seed {result['seed']}")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path
