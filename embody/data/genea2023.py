"""Reader for the GENEA 2023 dataset layout.

The layout is ``{trn,val,tst}/{main-agent,interloctr}/{bvh,wav,tsv}/`` plus ``metadata.csv`` in each
split; file names are ``<split>_2023_v0_<NNN>_<role>.<ext>``. A real download is large and a few takes
are imperfect (two empty transcripts, ``tst`` has no main-agent BVH), so the reader never crashes on a
single bad take: it returns every take it could pair, plus a list of problems that name the files.
Only a layout that cannot be a GENEA split at all raises :class:`DatasetError`.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

from embody.errors import EmbodyError

SPLITS = ("trn", "val", "tst")
ROLES = ("main-agent", "interloctr")
KINDS = ("bvh", "wav", "tsv")
METADATA_FIELDS = (
    "prefix",
    "main-agent_id",
    "main-agent_has_fingers",
    "interloctr_id",
    "interloctr_has_fingers",
)
# The two transcripts the dataset README lists as empty: the speaker says nothing in that take.
KNOWN_EMPTY_TRANSCRIPTS = frozenset({"trn_2023_v0_139_main-agent", "trn_2023_v0_181_interloctr"})
_NAME = re.compile(
    r"^(?P<prefix>(?P<split>trn|val|tst)_\d{4}_v\d+_(?P<num>\d{3,}))_(?P<role>main-agent|interloctr)$"
)


class DatasetError(EmbodyError, ValueError):
    """The folder is not a readable GENEA 2023 split (exit 2); the message names the file."""


@dataclass(frozen=True)
class RoleFiles:
    """One speaker's files in one take; a path is None when that file is absent."""

    role: str
    stem: str  # e.g. trn_2023_v0_000_main-agent
    bvh: Path | None
    wav: Path | None
    tsv: Path | None
    speaker_id: str | None
    has_fingers: bool | None


@dataclass(frozen=True)
class Take:
    """A main-agent take paired with its interlocutor (same prefix, same time line)."""

    split: str
    prefix: str  # e.g. trn_2023_v0_000
    main: RoleFiles
    interlocutor: RoleFiles

    def role(self, role: str) -> RoleFiles:
        return self.main if role == "main-agent" else self.interlocutor


@dataclass
class SplitScan:
    """Result of scanning one split: the takes that could be paired and what was wrong, by file name."""

    split: str
    root: Path
    takes: list[Take] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Interval:
    start: float
    end: float
    text: str


def _fingers(value: str, path: Path, line: int) -> bool:
    # The README says fingers_incl/fingers_excl, the baseline code compares with finger_incl: accept both.
    v = value.strip().lower()
    if v in ("fingers_incl", "finger_incl"):
        return True
    if v in ("fingers_excl", "finger_excl"):
        return False
    raise DatasetError(f"{path}:{line}: finger flag {value!r}: expected fingers_incl or fingers_excl")


def read_metadata(path: Path) -> dict[str, tuple[str, bool, str, bool]]:
    """``metadata.csv`` -> {prefix: (main id, main has fingers, interlocutor id, its finger flag)}."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: metadata.csv not found (expected one in every GENEA split folder)")
    out: dict[str, tuple[str, bool, str, bool]] = {}
    with path.open(newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise DatasetError(f"{path}: empty file, expected a header and one line per take")
    start = 0
    if rows[0] and rows[0][0].strip().lower() == "prefix":
        start = 1
    for i, row in enumerate(rows[start:], start=start + 1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 5:
            raise DatasetError(f"{path}:{i}: {len(row)} fields, expected 5 ({', '.join(METADATA_FIELDS)})")
        prefix, mid, mfing, iid, ifing = (c.strip() for c in row)
        if not mid.isdigit() or not iid.isdigit():
            raise DatasetError(f"{path}:{i}: speaker ids {mid!r}, {iid!r}: expected numbers")
        if prefix in out:
            raise DatasetError(f"{path}:{i}: prefix {prefix} listed twice")
        out[prefix] = (mid, _fingers(mfing, path, i), iid, _fingers(ifing, path, i))
    return out


def read_transcript(path: Path) -> list[Interval]:
    """A GENEA TSV (``start<TAB>end<TAB>text``, seconds, no header) -> intervals; an empty file -> []."""
    path = Path(path)
    out: list[Interval] = []
    for i, raw in enumerate(path.read_text(encoding="utf-8-sig").splitlines(), start=1):
        if not raw.strip():
            continue
        parts = raw.split("\t")
        if len(parts) < 2:
            raise DatasetError(f"{path}:{i}: expected start<TAB>end<TAB>text, got {raw[:60]!r}")
        try:
            start, end = float(parts[0]), float(parts[1])
        except ValueError:
            raise DatasetError(f"{path}:{i}: start/end {parts[0]!r}, {parts[1]!r} are not numbers") from None
        if not (end >= start >= 0.0):
            raise DatasetError(f"{path}:{i}: interval [{start}, {end}] is not 0 <= start <= end")
        out.append(Interval(start, end, parts[2].strip() if len(parts) > 2 else ""))
    return out


def _files_by_stem(folder: Path, ext: str) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() == f".{ext}" and p.is_file()}


def scan_split(root: Path, split: str) -> SplitScan:
    """Pair the files of ``root/<split>`` through its metadata.csv and report every mismatch by name.

    A take is kept when each role has its WAV and TSV and, except in ``tst`` main-agent, its BVH; it
    is dropped (with a problem line) otherwise. Files not listed in metadata.csv and metadata lines with
    no files are reported too.
    """
    split_dir = Path(root) / split
    if split not in SPLITS:
        raise DatasetError(f"{split}: unknown split, expected one of {', '.join(SPLITS)}")
    if not split_dir.is_dir():
        raise DatasetError(f"{split_dir}: split folder not found")
    meta_path = split_dir / "metadata.csv"
    meta = read_metadata(meta_path)
    scan = SplitScan(split=split, root=split_dir)
    files = {(role, kind): _files_by_stem(split_dir / role / kind, kind) for role in ROLES for kind in KINDS}
    for role in ROLES:
        if not (split_dir / role).is_dir():
            scan.problems.append(f"{split_dir / role}: folder missing")
    listed_stems = {f"{p}_{r}" for p in meta for r in ROLES}
    for (role, kind), by_stem in files.items():
        for stem, path in by_stem.items():
            m = _NAME.match(stem)
            if not m or m["role"] != role or m["split"] != split:
                scan.problems.append(f"{path}: name does not match {split}_2023_v0_NNN_{role}.{kind}")
            elif stem not in listed_stems:
                scan.problems.append(f"{path}: take {m['prefix']} is not listed in {meta_path}")
    for prefix, (mid, mfing, iid, ifing) in sorted(meta.items()):
        if not prefix.startswith(f"{split}_"):
            scan.problems.append(f"{meta_path}: prefix {prefix} does not belong to split {split}")
            continue
        roles: dict[str, RoleFiles] = {}
        missing: list[str] = []
        for role, sid, fing in (("main-agent", mid, mfing), ("interloctr", iid, ifing)):
            stem = f"{prefix}_{role}"
            got = {kind: files[(role, kind)].get(stem) for kind in KINDS}
            for kind in KINDS:
                if got[kind] is None and not (kind == "bvh" and split == "tst" and role == "main-agent"):
                    missing.append(str(split_dir / role / kind / f"{stem}.{kind}"))
            roles[role] = RoleFiles(role, stem, got["bvh"], got["wav"], got["tsv"], sid, fing)
        if missing:
            scan.problems.append(f"take {prefix} skipped: missing {', '.join(missing)}")
            continue
        scan.takes.append(Take(split, prefix, roles["main-agent"], roles["interloctr"]))
    return scan


def find_splits(root: Path) -> list[str]:
    """The splits present under a GENEA root; raises when there are none (wrong folder given)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    found = [s for s in SPLITS if (root / s).is_dir()]
    if not found:
        raise DatasetError(
            f"{root}: no GENEA 2023 split folder (expected trn/, val/ or tst/ holding main-agent/, "
            "interloctr/ and metadata.csv)"
        )
    return found


def scan_dataset(root: Path) -> list[SplitScan]:
    """Scan every split present under ``root``."""
    return [scan_split(root, s) for s in find_splits(root)]
