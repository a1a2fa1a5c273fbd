"""The shared config reader: every problem named by file and key path, unknown keys never ignored."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from embody.errors import EmbodyError
from embody.yamlconf import FAST_LOADER, Problems, Section, read_yaml_mapping

REPO = Path(__file__).resolve().parents[1]


class _Err(EmbodyError):
    pass


def test_read_yaml_mapping_errors(tmp_path):
    with pytest.raises(_Err, match="no such robot description"):
        read_yaml_mapping(tmp_path / "gone.yaml", _Err, "robot description")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(_Err, match=r"bad.yaml: line \d+: not valid YAML"):
        read_yaml_mapping(bad, _Err)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(_Err, match="expected a mapping at the top level, got an empty file"):
        read_yaml_mapping(empty, _Err)
    binary = tmp_path / "x.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(_Err, match="not a text file"):
        read_yaml_mapping(binary, _Err)
    ok = tmp_path / "ok.yaml"
    ok.write_text("a: 1\n")
    assert read_yaml_mapping(ok, _Err) == {"a": 1}


def test_unknown_key_is_reported_with_path_and_hint():
    p = Problems("op3.yaml", _Err)
    top = Section(p, {"validation": {"tracking_max_dg": 3}})
    val = top.section("validation")
    assert val.number("tracking_max_deg", 5.0, lo=0) == 5.0
    val.finish()
    top.finish()
    with pytest.raises(_Err) as info:
        p.raise_if_any()
    assert str(info.value) == (
        "op3.yaml: validation.tracking_max_dg: unknown key (did you mean 'tracking_max_deg'? "
        "expected one of: tracking_max_deg)"
    )


def test_ranges_types_and_every_problem_at_once():
    p = Problems("r.yaml", _Err)
    s = Section(p, {"baud": 4500000, "flag": "yes", "n": 2.5, "mode": "positon", "xs": [1, "a"]}, "bus")
    s.choice("baud", [57600, 1000000], 57600)
    s.boolean("flag", False)
    s.integer("n", 1)
    s.choice("mode", ["position", "extended_position"], "position")
    s.numbers("xs", [0.0, 0.0])
    s.finish()
    assert len(p.items) == 5
    assert p.items[0].startswith("r.yaml: bus.baud: 4500000 is not one of")
    assert "did you mean 'position'" in p.items[3]
    assert p.items[4].startswith("r.yaml: bus.xs[1]: expected a number")
    with pytest.raises(_Err, match="r.yaml: 5 problems"):
        p.raise_if_any()


def test_libyaml_reads_every_yaml_file_of_the_project_as_pyyaml_does():
    if FAST_LOADER is yaml.SafeLoader:
        pytest.skip("PyYAML built without libyaml: read_yaml_mapping uses PyYAML's own parser")
    files = sorted(p for p in REPO.rglob("*.yaml") if not {".venv", "demo", "build"} & set(p.parts))
    assert len(files) >= 10
    for f in files:
        text = f.read_text()
        assert yaml.load(text, Loader=FAST_LOADER) == yaml.safe_load(text), f


def test_a_bad_file_is_worded_by_pyyaml_whichever_parser_reads_it(tmp_path):
    """libyaml words some problems differently ("...not allowed in this context"): the message users and
    docs know is PyYAML's."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints:\n  head_pan: lo: -1\n")
    with pytest.raises(_Err) as err:
        read_yaml_mapping(bad, _Err)
    assert str(err.value) == f"{bad}: line 2: not valid YAML (mapping values are not allowed here)"


def test_numbers_out_of_range_and_nested_lists():
    p = Problems("f.yaml", _Err)
    s = Section(p, {"gain": -1, "joints": [{"id": 300}, {"id": 3}]})
    assert s.number("gain", 1.0, lo=0, lo_open=True) == 1.0
    ids = [j.integer("id", lo=0, hi=252) for j in s.each("joints")]
    assert ids == [None, 3]
    assert p.items == ["f.yaml: gain: -1 is out of range (0, inf)",
                       "f.yaml: joints[0].id: 300 is out of range [0, 252]"]
