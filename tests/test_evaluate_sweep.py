"""The guidance sweep (`embody evaluate OUT REF --checkpoint C --guidance ...`, embody.data.sweep).

The sampler is replaced by a stand-in whose output drifts from the reference motion in proportion to
the scale, so the plumbing (one speech pass per take, one sample per take and scale with the same
seed, per-scale folders scored by the real `evaluate_dirs`, table, plot, JSON) is checked quickly; the
real model's sweep is the one in docs/model.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from genea_layout import build_genea

from embody.cli import main
from embody.data.sweep import format_sweep, guidance_sweep, parse_scales
from embody.errors import UsageError


class DriftingGenerator:
    """Speech -> the reference take's own motion, its joints rotated by 0.3 * scale * noise."""

    def __init__(self, root):
        self.root = root
        self.speech_calls: list[str] = []
        self.sample_calls: list[tuple[str, float, int]] = []

    def speech(self, wav, tsv, interlocutor_wav, interlocutor_tsv):
        assert tsv.is_file() and interlocutor_wav is not None and interlocutor_wav.is_file()
        self.speech_calls.append(wav.stem)
        return wav.stem, None

    def sample(self, main, other, seed, guidance_scale):
        self.sample_calls.append((main, guidance_scale, seed))
        return main, guidance_scale, seed

    def to_motion(self, sample):
        from embody.motion import read_bvh

        stem, scale, seed = sample
        m = read_bvh(self.root / "val" / "main-agent" / "bvh" / f"{stem}.bvh").copy()
        rng = np.random.default_rng(seed)
        m.rotations = m.rotations + 0.3 * scale * rng.standard_normal(m.rotations.shape)
        m.euler_hint = None
        return m


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref")
    return build_genea(root, n_takes=2, seconds=4.0, splits=("val",), pop_frame=None)


def test_sweep_scores_every_scale_against_the_reference(reference, tmp_path):
    gen = DriftingGenerator(reference.root)
    out = tmp_path / "sweep"
    result = guidance_sweep(gen, reference.root / "val", out, [0.0, 1.0, 2.0], seed=5, progress=False)
    stems = ["val_2023_v0_000_main-agent", "val_2023_v0_001_main-agent"]
    assert gen.speech_calls == stems  # the speech of each take is computed once, for every scale
    assert gen.sample_calls == [(s, g, 5) for g in (0.0, 1.0, 2.0) for s in stems]
    for g in ("0", "1", "2"):
        assert sorted(p.stem for p in (out / f"guidance_{g}").glob("*.bvh")) == stems
    fgd = [r["fgd"] for r in result["rows"]]
    assert fgd[0] == pytest.approx(0.0, abs=1e-6) and fgd[0] < fgd[1] < fgd[2]  # scale 0 = the reference
    assert result["rows"][0]["beat_consistency"] == pytest.approx(result["reference"]["beat_consistency"])
    assert result["reference"]["beat_consistency"] is not None  # the reference WAVs were found
    saved = json.loads((out / "sweep.json").read_text())
    assert saved["rows"] == result["rows"] and set(saved["reports"]) == {"0", "1", "2"}
    table = (out / "sweep.md").read_text()
    assert table == format_sweep(result) + "\n" and table.count("\n") == 6  # header, rule, 3 scales, ref
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scales_are_parsed_strictly():
    assert parse_scales("0,0.5,1,1.5,2,3") == [0.0, 0.5, 1.0, 1.5, 2.0, 3.0]
    for bad, message in (("0,x", "'x' is not a number"), ("1,-1", "finite and >= 0"), ("1,1", "twice")):
        with pytest.raises(UsageError, match=message):
            parse_scales(bad)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--guidance", "0,1"], "needs both --guidance SCALES and --checkpoint C"),
        (["--checkpoint", "demo"], "needs both --guidance SCALES and --checkpoint C"),
        (["--guidance", "0,nan", "--checkpoint", "demo"], "scales must be finite"),
    ],
)
def test_sweep_bad_usage_is_one_error_line_exit_2(reference, tmp_path, capsys, extra, message):
    code = main(["evaluate", str(tmp_path / "out"), str(reference.root / "val"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1 and message in err
