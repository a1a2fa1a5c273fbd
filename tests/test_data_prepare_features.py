"""`embody prepare genea2023` with feature extraction, on tiny random data2vec models (no downloads)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from genea_layout import build_genea

from embody.cli import main

pytest.importorskip("torch")
pytest.importorskip("transformers")
tokenizers = pytest.importorskip("tokenizers")

def test_prepare_with_features_writes_the_training_cache(tmp_path, tiny_models):
    from embody.gesture import dataset

    lay = build_genea(tmp_path / "src", n_takes=2, seconds=3.0, splits=("trn", "val", "tst"), pop_frame=45)
    out = tmp_path / "out"
    audio, text = tiny_models
    args = ["prepare", "genea2023", str(lay.root), str(out), "--audio-model", str(audio)]
    args += ["--text-model", str(text), "--workers", "1", "--quiet"]
    assert main(args) == 0

    meta = dataset.read_meta(out)
    assert meta.feature_dim == 32 and meta.motion_dim == 97 and meta.skeleton_bvh is not None
    assert meta.motion_features["joints"][0] == "body_world"
    # the take with the planted pop is in exclude.txt, so it is kept out of the cache
    assert lay.pop[0] in (out / "exclude.txt").read_text()
    names = [p.stem for p in dataset.take_files(out, "trn")]
    assert names == ["trn_2023_v0_001", "trn_2023_v0_001_mirrored"]
    _, trn = dataset.load_cache(out, "trn")
    orig, mirr = trn
    assert orig.n_frames == 90 and orig.motion.shape == (90, 97)
    assert orig.interlocutor_motion.shape == (90, 97)
    for k in ("speaker_audio", "speaker_text", "interlocutor_audio", "interlocutor_text"):
        assert np.array_equal(getattr(orig, k), getattr(mirr, k))  # mirrored takes share the speech
    assert not np.allclose(orig.motion, mirr.motion)
    # the empty interlocutor transcript of trn 001 gives all-zero text features
    assert not orig.interlocutor_text.any() and orig.speaker_text.any()
    _, val = dataset.load_cache(out, "val")
    assert [t.name for t in val] == ["val_2023_v0_000", "val_2023_v0_001"]  # no mirrors outside trn
    _, tst = dataset.load_cache(out, "tst", need_motion=False)
    assert all(t.motion is None and t.interlocutor_motion is not None for t in tst)

    # The user keeps the flagged take after all: rerun picks it up, leaves the others alone.
    before = (out / "trn" / "trn_2023_v0_001.npz").stat().st_mtime_ns
    (out / "exclude.txt").write_text("# nothing excluded\n")
    assert main(args) == 0
    names = [p.stem for p in dataset.take_files(out, "trn")]
    assert names == [f"trn_2023_v0_00{i}{m}" for i in (0, 1) for m in ("", "_mirrored")]
    assert (out / "trn" / "trn_2023_v0_001.npz").stat().st_mtime_ns == before
    m = json.loads((out / "manifest.json").read_text())
    assert m["features"]["trn_2023_v0_000"]["status"] == "processed"
    assert m["summary"]["processed"] == []  # the cleaning was up to date


def test_missing_feature_model_is_a_clear_error(tmp_path, capsys):
    lay = build_genea(tmp_path / "src", n_takes=1, seconds=1.0, splits=("val",), pop_frame=None)
    out = tmp_path / "out"
    args = ["prepare", "genea2023", str(lay.root), str(out), "--audio-model", str(tmp_path / "no-model")]
    assert main(args + ["--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "no-model" in err
    # the cleaning itself was done and recorded before the feature stage failed
    assert (out / "cleaning_report.json").is_file()


def test_a_take_whose_interlocutor_pops_is_left_out_of_the_cache(tmp_path, tiny_models):
    from embody.gesture import dataset

    lay = build_genea(
        tmp_path / "src", n_takes=2, seconds=3.0, splits=("trn",), pop_frame=50, pop_role="interloctr"
    )
    stem = lay.pop[0]
    assert stem == "trn_2023_v0_000_interloctr"
    out = tmp_path / "out"
    audio, text = tiny_models
    args = ["prepare", "genea2023", str(lay.root), str(out), "--audio-model", str(audio)]
    assert main(args + ["--text-model", str(text), "--workers", "1", "--quiet"]) == 0
    assert stem in (out / "exclude.txt").read_text()  # proposed ...
    names = [p.stem for p in dataset.take_files(out, "trn")]
    assert names == ["trn_2023_v0_001", "trn_2023_v0_001_mirrored"]  # ... and kept out, with its mirror
    m = json.loads((out / "manifest.json").read_text())
    expected = {"status": "excluded", "reason": f"{stem} listed in exclude.txt"}
    assert m["features"]["trn_2023_v0_000"] == expected
