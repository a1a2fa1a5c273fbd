"""`embody prepare genea2023` end to end on a small GENEA-layout folder built in tmp_path."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf
from genea_layout import build_genea

from embody.cli import main
from embody.data.genea2023 import read_transcript


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    lay = build_genea(src, n_takes=2, seconds=4.0, splits=("trn", "tst"))
    out = tmp_path_factory.mktemp("out")
    assert (
        main(["prepare", "genea2023", str(src), str(out), "--no-features", "--workers", "2", "--quiet"]) == 0
    )
    return lay, out


def test_cleaned_audio_numerically(prepared):
    lay, out = prepared
    ramp = None
    ramps_checked = 0
    for wav in sorted(lay.root.glob("*/*/wav/*.wav")):
        rel = wav.relative_to(lay.root)
        cleaned = out / rel
        assert cleaned.is_file(), rel
        raw, sr = sf.read(wav, dtype="int16")
        got, sr2 = sf.read(cleaned, dtype="int16")
        assert sr2 == sr and got.shape == raw.shape and sf.info(str(cleaned)).subtype == "PCM_16"
        ramp = int(round(0.2 * sr))
        z0, z1 = lay.zero_spans[wav.stem]
        assert np.all(got[z0:z1] == 0) and np.all(got[raw == 0] == 0)  # zeros kept exactly
        words = read_transcript(lay.root / rel.parent.parent / "tsv" / f"{wav.stem}.tsv")
        inside = np.zeros(len(raw), bool)
        near = np.zeros(len(raw), bool)
        for w in words:
            a, b = int(round(w.start * sr)), int(round(w.end * sr))
            inside[a:b] = True
            near[max(a - ramp, 0) : b + ramp] = True
        assert np.all(got[~near] == 0), f"{rel}: not silent outside speech + ramps"
        if not words:
            assert not got.any()  # an empty transcript: the speaker never talks
            continue
        dc = raw[raw != 0].astype(float).mean()
        keep = inside & (raw != 0)
        assert abs(dc) > 100  # the builder planted a DC offset
        assert np.max(np.abs(got[keep] - (raw[keep] - dc))) <= 0.5 + 1e-9  # DC gone, speech intact
        # the ramp before a word that follows silence is 200 ms long (rising gain over exactly `ramp`
        # samples): before the first word, or after a pause longer than the previous word's falling ramp
        quiet_from = 0
        for w in words:
            a, b = int(round(w.start * sr)), int(round(w.end * sr))
            if a - ramp >= quiet_from + 10:
                seg_raw = raw[a - ramp : a].astype(float) - dc
                seg = got[a - ramp : a].astype(float)
                gain = np.divide(seg, seg_raw, out=np.full(ramp, np.nan), where=np.abs(seg_raw) > 2000)
                g = gain[np.isfinite(gain)]
                assert g.size > 10 and np.all(g > -0.01) and np.all(g < 1.01), f"{rel}: {w}"
                idx = np.flatnonzero(np.isfinite(gain))
                assert np.corrcoef(idx, g)[0, 1] > 0.9, f"{rel}: {w}"  # rising over the 200 ms
                assert np.all(got[a - ramp - 10 : a - ramp] == 0), f"{rel}: {w}"  # silent before it
                ramps_checked += 1
            quiet_from = b + ramp
    assert ramp is not None
    assert ramps_checked > 0  # the ramp was checked somewhere (with or without the shared samples)


def test_cleaning_report_flags_the_planted_pop(prepared):
    lay, out = prepared
    report = json.loads((out / "cleaning_report.json").read_text())
    stem, frame = lay.pop
    assert report["flagged"][stem][0] == frame
    assert set(report["flagged"][stem]) <= {frame, frame + 1}
    assert list(report["joints"][stem]) == ["b_l_wrist"]
    assert set(report["flagged"]) == {stem}
    # tst main-agent has no BVH: checked are the other 6 of the 8 role files
    assert len(report["checked"]) == 6 and "tst_2023_v0_000_main-agent" not in report["checked"]
    excl = (out / "exclude.txt").read_text()
    assert f"{stem}  # frames {frame}" in excl


def test_manifest_lists_processed_files(prepared):
    lay, out = prepared
    m = json.loads((out / "manifest.json").read_text())
    assert len(m["summary"]["processed"]) == 8 and m["summary"]["skipped"] == []
    entry = m["files"]["trn_2023_v0_000_main-agent"]
    assert (
        entry["status"] == "processed"
        and entry["outputs"]["wav"] == "trn/main-agent/wav/trn_2023_v0_000_main-agent.wav"
    )
    assert entry["audio"]["dc_removed"] != 0


def test_rerun_is_resumable_and_keeps_user_edits(tmp_path):
    lay = build_genea(tmp_path / "src", n_takes=2, seconds=2.0, splits=("trn",), pop_frame=30)
    out = tmp_path / "out"
    args = ["prepare", "genea2023", str(lay.root), str(out), "--no-features", "--workers", "1", "--quiet"]
    assert main(args) == 0
    (out / "exclude.txt").write_text("# the user decided to keep every take\n")
    mtime = (out / "trn/interloctr/wav/trn_2023_v0_001_interloctr.wav").stat().st_mtime_ns
    # touch one input: only that file is redone
    tsv = lay.root / "trn/main-agent/tsv/trn_2023_v0_001_main-agent.tsv"
    tsv.write_text(tsv.read_text() + "1.9\t1.95\tyes\n")
    assert main(args) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["summary"]["processed"] == ["trn_2023_v0_001_main-agent"]
    assert len(m["summary"]["up_to_date"]) == 3
    assert (out / "trn/interloctr/wav/trn_2023_v0_001_interloctr.wav").stat().st_mtime_ns == mtime
    assert (out / "exclude.txt").read_text() == "# the user decided to keep every take\n"


def test_bad_take_is_skipped_with_reason_not_fatal(tmp_path, capsys):
    lay = build_genea(tmp_path / "src", n_takes=2, seconds=1.0, splits=("val",), pop_frame=None)
    (lay.root / "val/interloctr/wav/val_2023_v0_001_interloctr.wav").write_bytes(b"RIFF....garbage")
    (lay.root / "val/main-agent/tsv/val_2023_v0_000_main-agent.tsv").unlink()
    out = tmp_path / "out"
    assert main(["prepare", "genea2023", str(lay.root), str(out), "--no-features", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "take val_2023_v0_000 skipped: missing" in text and "val_2023_v0_000_main-agent.tsv" in text
    assert "skipped: val_2023_v0_001_interloctr:" in text and "val_2023_v0_001_interloctr.wav" in text
    m = json.loads((out / "manifest.json").read_text())
    assert m["files"]["val_2023_v0_001_main-agent"]["status"] == "processed"


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: d, "no GENEA 2023 split folder"),
        (lambda d: d / "missing", "dataset folder not found"),
        (lambda d: (d / "trn" / "main-agent").mkdir(parents=True) or d, "metadata.csv not found"),
    ],
)
def test_bad_source_is_one_error_line_exit_2(tmp_path, capsys, make, message):
    src = make(tmp_path)
    args = ["prepare", "genea2023", str(src), str(tmp_path / "o"), "--no-features"]
    if message == "dataset folder not found":  # one case as a user's terminal runs it: a real process
        proc = subprocess.run([sys.executable, "-m", "embody", *args], capture_output=True, text=True,
                              timeout=120)
        code, err = proc.returncode, proc.stderr
    else:  # in-process: an exception main() does not turn into the error line fails as a traceback
        code, err = main(args), capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], err


def test_output_must_not_be_the_source(tmp_path, capsys):
    lay = build_genea(tmp_path, n_takes=1, seconds=1.0, splits=("val",), pop_frame=None)
    assert main(["prepare", "genea2023", str(lay.root), str(lay.root), "--no-features"]) == 2
    assert "must not be the dataset folder" in capsys.readouterr().err


def test_broken_bvh_is_reported_and_its_audio_still_cleaned(tmp_path, capsys):
    lay = build_genea(tmp_path / "src", n_takes=1, seconds=1.0, splits=("val",), pop_frame=None)
    bvh = lay.root / "val/interloctr/bvh/val_2023_v0_000_interloctr.bvh"
    bvh.write_text(bvh.read_text()[:5000])  # truncated in the HIERARCHY
    out = tmp_path / "out"
    assert main(["prepare", "genea2023", str(lay.root), str(out), "--no-features", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "skipped: val_2023_v0_000_interloctr (bvh): " in text and "val_2023_v0_000_interloctr.bvh" in text
    assert (out / "val/interloctr/wav/val_2023_v0_000_interloctr.wav").is_file()
    report = json.loads((out / "cleaning_report.json").read_text())
    assert report["checked"] == ["val_2023_v0_000_main-agent"]
