"""``embody prepare genea2023 SRC OUT``: cleaning and feature cache for the GENEA 2023 dataset.

Why it is built this way: the full dataset is hours of audio and mocap, a run can be interrupted, and
a few takes are always imperfect. So the pipeline

- runs the cleaning in parallel over files (a process pool), with a progress bar;
- is resumable: every finished file is recorded in ``OUT/manifest.json`` together with the size and
  modification time of its inputs and the settings; a rerun skips what is up to date;
- never stops on one bad take: what could not be used is recorded in the manifest with the reason
  (missing file, unreadable WAV, malformed BVH), and the run goes on.

Outputs (everything under OUT):

- ``<split>/<role>/wav/<same name>.wav``: cleaned audio (DC removed over the non-zero samples,
  muted outside the speaker's own transcript with 200 ms ramps), same rate and sample format.
- ``cleaning_report.json``: ``{"flagged": {"<take file stem>": [frame, ...]}, "joints": {stem:
  {joint: [frame, ...]}}, "checked": [stems], "settings": {...}}`` from the Hampel pop detector.
- ``review.html``: the flagged takes for a manual check (per event the joint's speed with the spike
  threshold and a strip of the skeleton there; self-contained, see :mod:`embody.data.review`).
- ``exclude.txt``: the takes to keep out of training, one stem per line, ``#`` comments. Written with
  the flagged takes the first time; afterwards only newly flagged takes are appended, so a take the
  user deleted from the list stays included.
- ``manifest.json``: per file and per take, what was processed, what was skipped and why.
- with features (default): the training cache of ``embody.gesture.dataset`` directly in OUT
  (``meta.json``, ``skeleton.bvh``, ``<split>/<take>.npz``; mirrored trn takes as
  ``<take>_mirrored.npz`` sharing the original's speech features). A take is left out of (and removed
  from) the cache when its main agent's or its interlocutor's stem is in ``exclude.txt``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from embody.data.audio_cleaning import RAMP_S, clean_wav_file
from embody.data.genea2023 import ROLES, DatasetError, Take, read_transcript, scan_dataset
from embody.data.mocap_cleaning import HampelSettings, flagged_frames
from embody.data.review import FlaggedTake, write_review
from embody.errors import EmbodyError
from embody.gesture.config import DEFAULT_AUDIO_MODEL, DEFAULT_TEXT_MODEL

MANIFEST_FORMAT = "embody-prepare/1"


@dataclass
class PrepareOptions:
    features: bool = True
    workers: int | None = None
    progress: bool = True
    ramp_s: float = RAMP_S
    hampel: HampelSettings = field(default_factory=HampelSettings)
    audio_model: str = DEFAULT_AUDIO_MODEL
    text_model: str = DEFAULT_TEXT_MODEL
    device: str = "cpu"
    mirror: bool = True


@dataclass
class PrepareResult:
    out: Path
    processed: list[str]
    up_to_date: list[str]
    skipped: list[dict[str, str]]
    flagged: dict[str, list[int]]
    cache_takes: list[str]

    def summary(self) -> str:
        return (
            f"{len(self.processed)} file(s) processed, {len(self.up_to_date)} up to date, "
            f"{len(self.skipped)} skipped, {len(self.flagged)} take(s) with popping joints; "
            f"{len(self.cache_takes)} take(s) in the feature cache -> {self.out}"
        )


# ------------------------------------------------------------------------------------------ helpers
def _signature(paths: list[Path | None]) -> dict[str, list[int]]:
    out = {}
    for p in paths:
        if p is not None:
            st = p.stat()
            out[str(p)] = [st.st_size, st.st_mtime_ns]
    return out


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)


def _load_manifest(out: Path) -> dict:
    path = out / "manifest.json"
    if not path.is_file():
        return {}
    try:
        m = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(
            f"{path}:{exc.lineno}: invalid JSON ({exc.msg}); delete it to start afresh"
        ) from None
    if m.get("format") != MANIFEST_FORMAT:
        raise DatasetError(f"{path}: format {m.get('format')!r}, expected {MANIFEST_FORMAT!r}")
    return m


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="file", disable=not enabled or total == 0, leave=False)


# ------------------------------------------------------------------------------------------ cleaning
def _clean_one(job: dict) -> dict:
    """Clean one speaker's WAV and check their BVH (runs in a worker process)."""
    result: dict[str, Any] = {"stem": job["stem"]}
    try:
        words = read_transcript(Path(job["tsv"]))
        intervals = [(w.start, w.end) for w in words]
        result["audio"] = clean_wav_file(Path(job["wav"]), Path(job["out_wav"]), intervals, job["ramp_s"])
        result["audio"]["speech_intervals"] = len(intervals)
        result["status"] = "processed"
    except EmbodyError as exc:
        return {**result, "status": "skipped", "reason": str(exc)}
    except (OSError, ValueError) as exc:  # unreadable file, truncated data
        return {**result, "status": "skipped", "reason": f"{type(exc).__name__}: {exc}"}
    if job["bvh"] is None:
        return result
    # The audio is usable even when the BVH is not: the mocap problem is recorded on its own.
    try:
        from embody.data.mocap_cleaning import check_motion
        from embody.motion import read_bvh

        motion = read_bvh(job["bvh"])
        per_joint = check_motion(motion, settings=HampelSettings(**job["hampel"]))
        result["mocap"] = {"frames": motion.n_frames, "fps": motion.fps, "flagged": per_joint}
    except EmbodyError as exc:
        result["mocap_error"] = str(exc)
    except (OSError, ValueError) as exc:
        result["mocap_error"] = f"{type(exc).__name__}: {exc}"
    return result


def _jobs(takes: list[Take], out: Path, opts: PrepareOptions) -> list[dict]:
    jobs = []
    for take in takes:
        for role in ROLES:
            rf = take.role(role)
            jobs.append(
                {
                    "stem": rf.stem,
                    "split": take.split,
                    "role": role,
                    "take": take.prefix,
                    "wav": str(rf.wav),
                    "tsv": str(rf.tsv),
                    "bvh": str(rf.bvh) if rf.bvh else None,
                    "out_wav": str(out / take.split / role / "wav" / rf.wav.name),
                    "ramp_s": opts.ramp_s,
                    "hampel": asdict(opts.hampel),
                    "inputs": _signature([rf.wav, rf.tsv, rf.bvh]),
                }
            )
    return jobs


def _settings(opts: PrepareOptions) -> dict:
    return {"ramp_s": opts.ramp_s, "hampel": asdict(opts.hampel)}


def _run_parallel(fn: Callable[[dict], dict], jobs: list[dict], workers: int, on_done, bar) -> None:
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            on_done(job, fn(job))
            bar.update(1)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(fn, job): job for job in jobs}
        for fut in as_completed(futures):
            on_done(futures[fut], fut.result())
            bar.update(1)


def _update_exclusions(out: Path, manifest: dict, flagged: dict[str, list[int]]) -> None:
    path = out / "exclude.txt"
    proposed = set(manifest.get("exclusions_proposed", []))
    new = sorted(s for s in flagged if s not in proposed)
    if not path.exists():
        lines = [
            "# Takes kept out of training (one take file stem per line; '#' starts a comment).",
            "# Proposed by `embody prepare` from cleaning_report.json (frames with popping joints).",
            "# Delete a line to train on that take anyway; add a stem to exclude it.",
            "# Rerun `embody prepare` after editing: the feature cache follows this list.",
        ]
        lines += [f"{s}  # frames {_frames_text(flagged[s])}" for s in sorted(flagged)]
        path.write_text("\n".join(lines) + "\n")
    elif new:
        with path.open("a") as fh:
            fh.writelines(f"{s}  # frames {_frames_text(flagged[s])}\n" for s in new)
    manifest["exclusions_proposed"] = sorted(proposed | set(flagged))


def _frames_text(frames: list[int]) -> str:
    text = ", ".join(str(f) for f in frames[:12])
    return text + (f", ... ({len(frames)} in all)" if len(frames) > 12 else "")


def read_exclusions(path: Path) -> set[str]:
    """Stems listed in an exclusion file (comments and blank lines ignored); a missing file is empty."""
    path = Path(path)
    if not path.is_file():
        return set()
    out = set()
    for line in path.read_text().splitlines():
        s = line.split("#", 1)[0].strip()
        if s:
            out.add(s)
    return out


# ------------------------------------------------------------------------------------------ pipeline
def prepare_genea2023(src: Path, out: Path, opts: PrepareOptions | None = None) -> PrepareResult:
    """Clean (and, unless ``opts.features`` is False, featurise) a GENEA 2023 download into ``out``."""
    opts = opts or PrepareOptions()
    src, out = Path(src), Path(out)
    scans = scan_dataset(src)
    if out.resolve() == src.resolve():
        raise DatasetError(
            f"{out}: the output folder must not be the dataset folder (cleaning would overwrite it)"
        )
    out.mkdir(parents=True, exist_ok=True)
    manifest = _load_manifest(out)
    settings = _settings(opts)
    files: dict[str, dict] = manifest.get("files", {})
    manifest.update(format=MANIFEST_FORMAT, source=str(src.resolve()), settings=settings)
    manifest["problems"] = [p for s in scans for p in s.problems]
    takes = [t for s in scans for t in s.takes]

    jobs = _jobs(takes, out, opts)
    todo, up_to_date = [], []
    for job in jobs:
        prev = files.get(job["stem"])
        if (
            prev
            and prev.get("status") == "processed"
            and prev.get("inputs") == job["inputs"]
            and prev.get("settings") == settings
            and Path(job["out_wav"]).is_file()
        ):
            up_to_date.append(job["stem"])
        else:
            todo.append(job)
    processed: list[str] = []
    manifest_path = out / "manifest.json"

    def on_done(job: dict, res: dict) -> None:
        entry = {
            "split": job["split"],
            "role": job["role"],
            "take": job["take"],
            "inputs": job["inputs"],
            "settings": settings,
            "status": res["status"],
        }
        if res["status"] == "processed":
            entry["outputs"] = {"wav": str(Path(job["out_wav"]).relative_to(out))}
            entry["audio"] = res["audio"]
            if "mocap" in res:
                entry["mocap"] = res["mocap"]
            if "mocap_error" in res:
                entry["mocap_error"] = res["mocap_error"]
            processed.append(job["stem"])
        else:
            entry["reason"] = res["reason"]
        files[job["stem"]] = entry
        manifest["files"] = files
        _write_json(manifest_path, manifest)  # after every file: an interrupted run loses nothing

    workers = opts.workers or min(os.cpu_count() or 1, 8)
    with _progress(len(todo), "cleaning", opts.progress) as bar:
        _run_parallel(_clean_one, todo, workers, on_done, bar)
    manifest["files"] = files

    # Cleaning report over every checked BVH of this dataset (also those up to date from earlier runs).
    current = {j["stem"] for j in jobs}
    joints: dict[str, dict[str, list[int]]] = {}
    checked = []
    for stem in sorted(current):
        entry = files.get(stem, {})
        mocap = entry.get("mocap") if entry.get("status") == "processed" else None
        if mocap is not None:
            checked.append(stem)
            if mocap["flagged"]:
                joints[stem] = mocap["flagged"]
    flagged = {s: flagged_frames(j) for s, j in joints.items()}
    _write_json(
        out / "cleaning_report.json",
        {"flagged": flagged, "joints": joints, "checked": checked, "settings": settings},
    )
    _update_exclusions(out, manifest, flagged)
    bvh_of = {j["stem"]: j["bvh"] for j in jobs}
    write_review(
        out / "review.html",
        [FlaggedTake(s, Path(bvh_of[s]), j) for s, j in joints.items()],
        opts.hampel,
    )

    cache_takes: list[str] = []
    if opts.features:
        from embody.data.features_stage import build_cache

        cache_takes = build_cache(takes, out, files, manifest, opts, read_exclusions(out / "exclude.txt"))

    skipped = [{"item": p, "reason": "dataset layout"} for p in manifest["problems"]]
    skipped += [
        {"item": s, "reason": files[s]["reason"]} for s in sorted(current) if files[s]["status"] == "skipped"
    ]
    skipped += [
        {"item": f"{s} (bvh)", "reason": files[s]["mocap_error"]}
        for s in sorted(current)
        if "mocap_error" in files[s]
    ]
    skipped += [
        {"item": t, "reason": e["reason"]}
        for t, e in sorted(manifest.get("features", {}).items())
        if e.get("status") == "skipped"
    ]
    manifest["summary"] = {
        "processed": sorted(processed),
        "up_to_date": sorted(up_to_date),
        "skipped": skipped,
        "flagged_takes": sorted(flagged),
        "cache_takes": cache_takes,
    }
    _write_json(manifest_path, manifest)
    return PrepareResult(out, sorted(processed), sorted(up_to_date), skipped, flagged, cache_takes)
