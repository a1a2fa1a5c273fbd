"""The feature stage of ``embody prepare``: cleaned speech + BVH -> the gesture model's training cache.

Kept apart from :mod:`embody.data.prepare` because it imports torch and transformers (through
``embody.gesture.features``), which ``--no-features`` runs must not need. It runs in the main process,
one take after the other: the data2vec models are loaded once and torch already uses every core.

Per take it writes ``OUT/<split>/<prefix>.npz`` in the format of :mod:`embody.gesture.dataset` (main
agent's speech, interlocutor's speech, both agents' LDA motion features on the main agent's 30 fps
frame grid) and, for trn takes, ``<prefix>_mirrored.npz``: the mirror image of both agents' motion with
the *same* speech arrays as the original (speech has no left and right).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from embody.data.augment import mirrored_features, mirrored_name
from embody.data.genea2023 import Take
from embody.errors import EmbodyError


def _fit(x: np.ndarray, n: int) -> np.ndarray:
    """Crop or edge-pad (T, D) to n frames (the two agents' BVHs can differ by a frame)."""
    if len(x) >= n:
        return x[:n]
    return np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)], axis=0)


def _sig(paths: list[Path | None]) -> dict[str, list[int]]:
    out = {}
    for p in paths:
        if p is not None and p.exists():
            st = p.stat()
            out[str(p)] = [st.st_size, st.st_mtime_ns]
    return out


def build_cache(
    takes: list[Take], out: Path, files: dict, manifest: dict, opts: Any, excluded: set[str]
) -> list[str]:
    """Write the training cache for ``takes`` into ``out``; returns the cache take names present."""
    from embody.gesture import dataset
    from embody.motion import read_bvh, write_bvh
    from embody.motion.features import FeatureSpec, motion_to_features

    spec = FeatureSpec.twh_body()
    state: dict[str, dict] = manifest.setdefault("features", {})
    models: dict[str, Any] = {}
    model_ids = {"audio": str(opts.audio_model), "text": str(opts.text_model)}

    def extractors():
        if not models:
            from embody.gesture.features import AudioFeatures, TextFeatures

            models["audio"] = AudioFeatures(opts.audio_model, device=opts.device)
            models["text"] = TextFeatures(opts.text_model, device=opts.device)
        return models["audio"], models["text"]

    from embody.data.prepare import _progress, _write_json

    present: list[str] = []
    skeleton_written = (out / "skeleton.bvh").is_file()
    with _progress(len(takes), "features", opts.progress) as bar:
        for take in takes:
            bar.update(1)
            names = [take.prefix] + (
                [mirrored_name(take.prefix)] if opts.mirror and take.split == "trn" else []
            )
            paths = [out / take.split / f"{n}.npz" for n in names]
            # both agents: CSMP trains on the interlocutor's motion too, so its pops matter as much
            listed = [s for s in (take.main.stem, take.interlocutor.stem) if s in excluded]
            if take.split != "tst" and listed:
                for p in paths:
                    p.unlink(missing_ok=True)
                state[take.prefix] = {
                    "status": "excluded",
                    "reason": f"{', '.join(listed)} listed in exclude.txt",
                }
                continue
            bad = [
                s
                for s in (take.main.stem, take.interlocutor.stem)
                if files.get(s, {}).get("status") != "processed"
            ]
            if bad:
                state[take.prefix] = {"status": "skipped", "reason": f"cleaning failed for {', '.join(bad)}"}
                continue
            clean = {
                r: out / files[take.role(r).stem]["outputs"]["wav"] for r in ("main-agent", "interloctr")
            }
            sig = _sig(
                [clean["main-agent"], clean["interloctr"], take.main.tsv, take.interlocutor.tsv]
                + [take.main.bvh, take.interlocutor.bvh]
            )
            key = {"inputs": sig, "models": model_ids, "mirror": bool(opts.mirror), "motion_dim": spec.dim}
            prev = state.get(take.prefix, {})
            if (
                prev.get("status") == "processed"
                and prev.get("key") == key
                and all(p.is_file() for p in paths)
            ):
                present += names
                continue
            try:
                afx, tfx = extractors()
                from embody.gesture.features import speech_features

                main_motion = read_bvh(take.main.bvh) if take.main.bvh else None
                other_motion = read_bvh(take.interlocutor.bvh) if take.interlocutor.bvh else None
                n = main_motion.n_frames if main_motion is not None else None
                sp = speech_features(clean["main-agent"], take.main.tsv, afx, tfx, n_frames=n)
                n = sp.n_frames
                it = speech_features(clean["interloctr"], take.interlocutor.tsv, afx, tfx, n_frames=n)
                motion = _fit(motion_to_features(main_motion, spec), n) if main_motion is not None else None
                other = _fit(motion_to_features(other_motion, spec), n) if other_motion is not None else None
                speech = dict(
                    speaker_audio=sp.audio,
                    speaker_text=sp.text,
                    interlocutor_audio=it.audio,
                    interlocutor_text=it.text,
                )
                dataset.write_take(
                    out, take.prefix, **speech, motion=motion, interlocutor_motion=other, split=take.split
                )
                if len(names) > 1 and main_motion is not None:
                    m_main = _fit(mirrored_features(main_motion, spec), n)
                    m_other = (
                        _fit(mirrored_features(other_motion, spec), n) if other_motion is not None else None
                    )
                    dataset.write_take(
                        out, names[1], **speech, motion=m_main, interlocutor_motion=m_other, split=take.split
                    )
                if not skeleton_written and main_motion is not None:
                    # The reference pose for joints outside the feature vector: a training take's frame 0.
                    write_bvh(main_motion.slice(0, 1), out / "skeleton.bvh")
                    skeleton_written = True
                state[take.prefix] = {"status": "processed", "key": key, "frames": n, "takes": names}
                manifest["cache_feature_dim"] = int(afx.dim)
                present += names
            except EmbodyError as exc:
                if type(exc).__name__ == "ModelNotAvailable":
                    raise
                state[take.prefix] = {"status": "skipped", "reason": str(exc)}
            except (OSError, ValueError) as exc:
                state[take.prefix] = {"status": "skipped", "reason": f"{type(exc).__name__}: {exc}"}
            _write_json(out / "manifest.json", manifest)
    if present:
        feature_dim = int(manifest.get("cache_feature_dim", 768))
        skeleton_text = (out / "skeleton.bvh").read_text() if skeleton_written else None
        dataset.write_meta(
            out,
            motion_dim=spec.dim,
            skeleton_bvh_text=skeleton_text,
            motion_features={
                "kind": "lda",
                "joints": list(spec.joints),
                "translation_joints": list(spec.translation_joints),
            },
            audio_model=model_ids["audio"],
            text_model=model_ids["text"],
            feature_dim=feature_dim,
        )
    return sorted(present)
