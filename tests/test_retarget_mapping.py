"""``retarget.mapping.parse_mapping``: one parser per part of the ``retarget:`` section, all reading through
``embody.yamlconf.Section``, so every problem of a section is found in one pass, each naming its key path,
and a key only some kind of entry takes is refused on the others."""

from __future__ import annotations

import copy

import pytest

from embody.robot import load_robot
from retarget import RetargetError
from retarget.mapping import RetargetMapping, parse_mapping


@pytest.fixture(scope="module")
def op3_section():
    spec = load_robot("op3")
    return spec.retarget, list(spec.joint_names)


def _parse(section: dict, joints: list[str]) -> RetargetMapping:
    return parse_mapping(section, "op3.yaml", joints)


def test_every_problem_of_the_section_is_reported_at_once_on_one_line(op3_section):
    raw, joints = op3_section
    bad = copy.deepcopy(raw)
    bad["posture_wieght"] = 0.1
    bad["terms"]["l_hand"]["weight"] = -1
    bad["iterations"] = 0
    bad["planner"] = "causl"
    with pytest.raises(RetargetError) as exc:
        _parse(bad, joints)
    text = str(exc.value)
    assert "\n" not in text and text.startswith("op3.yaml: 4 problems: ")
    for part in ("retarget.posture_wieght: unknown key (did you mean 'posture_weight'?",
                 "retarget.terms.l_hand.weight: -1 is out of range [0, inf)",
                 "retarget.iterations: 0 is out of range [1, inf)",
                 "retarget.planner: 'causl' is not one of 'optimise', 'causal' (did you mean 'causal'?)"):
        assert part in text


def test_a_key_of_another_term_kind_is_unknown(op3_section):
    raw, joints = op3_section
    bad = copy.deepcopy(raw)
    bad["terms"]["head"]["from"] = "l_shoulder"  # an orientation term has no `from`
    with pytest.raises(RetargetError, match=r"retarget.terms.head.from: unknown key"):
        _parse(bad, joints)


def test_the_frame_and_bounds_are_checked_in_their_own_parsers(op3_section):
    raw, joints = op3_section
    bad = copy.deepcopy(raw)
    bad["frame"] = {"body": "body_link", "up": "+q"}
    bad["bounds"] = {"l_el": [0], "knee": [0, 1]}
    with pytest.raises(RetargetError) as exc:
        _parse(bad, joints)
    text = str(exc.value)
    for part in ("retarget.frame.up: axis '+q' is not one of",
                 "retarget.bounds.l_el: expected 2 values, got 1",
                 "retarget.bounds.knee: not one of retarget.joints"):
        assert part in text


def test_unset_values_take_the_dataclass_defaults(op3_section):
    raw, joints = op3_section
    lean = {k: v for k, v in raw.items() if k not in ("posture_weight", "continuity_weight", "iterations",
                                                      "smoothing_hz", "amplitude", "joint_margin_deg",
                                                      "planner", "collision")}
    got = _parse(lean, joints)
    fields = RetargetMapping.__dataclass_fields__
    for name in ("posture_weight", "continuity_weight", "damping", "iterations", "smoothing_hz", "amplitude",
                 "joint_margin", "planner"):
        assert getattr(got, name) == fields[name].default, name
    assert got.collision == fields["collision"].default
