"""docs/robots.md's schema table lists exactly the keys the robot loader knows, section by section: the
loader names its known keys when it meets an unknown one, so the test asks it, and the docs cannot
drift from the code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from robot_yaml import op3_raw, write_robot

from embody.robot import RobotSpecError, load_robot

DOC = Path(__file__).resolve().parents[1] / "docs" / "robots.md"
COUPLING = {"joints": ["head_pan", "head_tilt"], "servo_from_joint": [[1.0, 0.0], [0.0, 1.0]]}


def _documented() -> set[str]:
    text = DOC.read_text()
    table = text[text.index("### Schema"):text.index("### 2a.")]
    return {m.group(1) for m in re.finditer(r"^\| `([^`]+)` \|", table, re.M)}


def _known(tmp_path: Path, where: str) -> set[str]:
    """The keys the loader expects at ``where`` (a dotted path; ``joints.0`` the first joint)."""
    raw = op3_raw()
    raw["couplings"] = [dict(COUPLING)]
    raw["joints"][0]["gains"] = {"p": 800, "i": 0, "d": 0}
    node = raw
    for part in where.split(".") if where else []:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    node["zz_not_a_key"] = 1
    with pytest.raises(RobotSpecError) as exc:
        load_robot(write_robot(tmp_path, raw))
    (line,) = [p for p in exc.value.problems if "zz_not_a_key" in p]
    return set(re.search(r"expected one of: ([^)]*)\)", line).group(1).split(", "))


SECTIONS = {  # loader section -> prefix of its keys in the docs' table
    "": "", "bus": "bus.", "joints.0": "joints[].", "joints.0.gains": "joints[].gains.",
    "couplings.0": "couplings[].", "validation": "validation.", "validation.camera": "validation.camera.",
    "monitoring": "monitoring.",
}


@pytest.mark.parametrize("section", list(SECTIONS), ids=[s or "top" for s in SECTIONS])
def test_schema_table_matches_the_loader(tmp_path, section):
    prefix = SECTIONS[section]
    known = {prefix + k for k in _known(tmp_path, section)}
    documented = {k for k in _documented() if k.startswith(prefix) and "." not in k[len(prefix):]
                  and (prefix or not k.startswith(("joints[]", "couplings[]", "standing_pose")))}
    # a section's own name is a key of its parent, documented by its members
    nested = {prefix + s.split(".")[-1] for s in SECTIONS if s.startswith(section) and s != section
              and s.count(".") == section.count(".") + (1 if section else 0)}
    if section == "":
        nested |= {"joint_defaults", "joints", "couplings", "standing_pose", "bus", "buses", "validation",
                   "monitoring"}
    elif section == "joints.0":
        nested |= {"joints[].gains"}
    elif section == "validation":
        nested |= {"validation.camera"}
    assert documented == known - nested, (sorted(known - nested - documented), sorted(documented - known))


def test_joint_defaults_take_the_joint_keys(tmp_path):
    joint = _known(tmp_path, "joints.0")
    defaults = _known(tmp_path, "joint_defaults")
    assert defaults == joint - {"name", "id"}
