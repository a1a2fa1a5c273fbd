"""The GENEA 2023 layout reader (embody.data.genea2023)."""

from __future__ import annotations

import pytest
from genea_layout import build_genea

from embody.data import genea2023 as G


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    return build_genea(tmp_path_factory.mktemp("genea"), seconds=2.0, pop_frame=None)


def test_pairs_takes_with_ids_fingers_and_roles(layout):
    scans = {s.split: s for s in G.scan_dataset(layout.root)}
    assert set(scans) == {"trn", "val", "tst"}
    trn = scans["trn"]
    assert trn.problems == []
    assert [t.prefix for t in trn.takes] == ["trn_2023_v0_000", "trn_2023_v0_001"]
    t = trn.takes[1]
    assert t.main.stem == "trn_2023_v0_001_main-agent" and t.interlocutor.stem == "trn_2023_v0_001_interloctr"
    assert (t.main.speaker_id, t.main.has_fingers) == ("11", True)
    assert (t.interlocutor.speaker_id, t.interlocutor.has_fingers) == ("21", False)
    assert t.main.bvh.name == "trn_2023_v0_001_main-agent.bvh" and t.interlocutor.wav.exists()


def test_tst_has_no_main_agent_bvh_and_is_still_complete(layout):
    tst = G.scan_split(layout.root, "tst")
    assert tst.problems == [] and len(tst.takes) == 2
    assert all(t.main.bvh is None and t.interlocutor.bvh is not None for t in tst.takes)


def test_empty_transcript_reads_as_no_speech(layout):
    take = G.scan_split(layout.root, "trn").takes[-1]
    assert take.interlocutor.tsv.read_text() == ""
    assert G.read_transcript(take.interlocutor.tsv) == []
    words = G.read_transcript(take.main.tsv)
    assert words and all(w.end >= w.start for w in words)


def test_missing_and_unlisted_files_are_reported_by_name(tmp_path):
    lay = build_genea(tmp_path, n_takes=3, seconds=1.0, splits=("val",), pop_frame=None)
    (lay.root / "val/interloctr/wav/val_2023_v0_001_interloctr.wav").unlink()
    (lay.root / "val/main-agent/bvh/val_2023_v0_002_main-agent.bvh").rename(
        lay.root / "val/main-agent/bvh/val_2023_v0_009_main-agent.bvh"
    )
    (lay.root / "val/main-agent/tsv/notes.tsv").write_text("")
    scan = G.scan_split(lay.root, "val")
    assert [t.prefix for t in scan.takes] == ["val_2023_v0_000"]
    text = "\n".join(scan.problems)
    assert "take val_2023_v0_001 skipped: missing" in text and "val_2023_v0_001_interloctr.wav" in text
    assert "val_2023_v0_002_main-agent.bvh" in text
    assert "val_2023_v0_009_main-agent.bvh: take val_2023_v0_009 is not listed" in text
    assert "notes.tsv: name does not match" in text


def test_metadata_errors_name_file_and_line(tmp_path):
    p = tmp_path / "metadata.csv"
    p.write_text("prefix,a,b,c,d\nval_2023_v0_000,10,fingers_maybe,11,fingers_excl\n")
    with pytest.raises(G.DatasetError, match=r"metadata.csv:2: finger flag 'fingers_maybe'"):
        G.read_metadata(p)
    p.write_text("prefix,a,b,c,d\nval_2023_v0_000,10,fingers_incl\n")
    with pytest.raises(G.DatasetError, match=r"metadata.csv:2: 3 fields, expected 5"):
        G.read_metadata(p)
    p.write_text("val_2023_v0_000,10,finger_incl,11,finger_excl\n")  # the baseline's spelling, no header
    assert G.read_metadata(p) == {"val_2023_v0_000": ("10", True, "11", False)}
    with pytest.raises(G.DatasetError, match="metadata.csv not found"):
        G.read_metadata(tmp_path / "nope" / "metadata.csv")


def test_bad_transcript_line_named(tmp_path):
    p = tmp_path / "x.tsv"
    p.write_text("0.1\t0.4\thello\nzero\t1\tbad\n")
    with pytest.raises(G.DatasetError, match=r"x.tsv:2: start/end 'zero'"):
        G.read_transcript(p)
    p.write_text("0.5\t0.4\tbackwards\n")
    with pytest.raises(G.DatasetError, match=r"x.tsv:1: interval"):
        G.read_transcript(p)


def test_not_a_dataset_folder(tmp_path):
    with pytest.raises(G.DatasetError, match="no GENEA 2023 split folder"):
        G.find_splits(tmp_path)
    with pytest.raises(G.DatasetError, match="dataset folder not found"):
        G.find_splits(tmp_path / "missing")
