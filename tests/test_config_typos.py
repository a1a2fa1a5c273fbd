"""A typo or an out-of-range value in any section of any YAML file: exit 2 and one ``error:`` line that
names the key path, through the CLI, before anything moves (issue 15 "Safety first", issue 17).

Each case edits the shipped OP3 description (tests/robot_yaml.py) or writes a small file of another kind
(calibration, VRM mapping) and runs the command a user would: ``embody robot PATH``, which loads every
section (and checks ``retarget:`` through retarget/'s own parser), or ``embody avatar`` for a VRM mapping.
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from conftest import shared_path
from robot_yaml import op3_raw, write_robot

from embody.cli import main


def _set(raw: dict, path: str, value) -> None:
    """``raw[a][b]... = value`` for ``path`` "a.b" (list indices as numbers); ``value`` DELETE removes."""
    *head, last = path.split(".")
    node = raw
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    node[int(last) if isinstance(node, list) else last] = value


COUPLED = {"joints": ["head_pan", "head_tilt"], "servo_from_joint": [[1.0, 0.5], [-1.0, 0.5]]}

# (case id, edits {dotted key: value}, key path and message the error line must contain)
ROBOT_CASES = [
    ("top-typo", {"rate_hx": 30}, "rate_hz"),
    ("top-range", {"rate_hz": -5}, "rate_hz: -5 Hz is out of range"),
    ("bus-typo", {"bus.baudrat": 1000000}, "bus.baudrat: unknown key (did you mean 'baudrate'?"),
    ("bus-range", {"bus.baudrate": 4500000}, "bus.baudrate: 4500000 cannot be opened by dynamixel-sdk"),
    ("bus-servo-baud", {"bus.baudrate": 1234567},
     "bus.baudrate: 1234567 is not a baud rate Dynamixel servos"),
    ("bus-protocol", {"bus.protocol": 3.0}, "bus.protocol: 3.0 is not one of 1.0, 2.0"),
    ("defaults-typo", {"joint_defaults.max_velocty": 100},
     "joint_defaults.max_velocty: unknown key (did you mean 'max_velocity'?"),
    ("defaults-range", {"joint_defaults.max_velocity": -1},
     "joint_defaults.max_velocity: -1 deg/s is out of range"),
    ("joint-typo", {"joints.0.zero_ofset": 1},
     "joints[0] (r_sho_pitch).zero_ofset: unknown key (did you mean "
     "'zero_offset'?"),
    ("joint-range", {"joints.0.gear_ratio": 500}, "joints[0] (r_sho_pitch).gear_ratio: 500 is out of range"),
    ("joint-model", {"joints.0.model": "XM430-W35"},
     "joints[0] (r_sho_pitch).model: unknown servo model 'XM430-W35' (known: "),
    ("joint-gear-zero", {"joints.0.gear_ratio": 0},
     "joints[0] (r_sho_pitch).gear_ratio: 0 is not a gear ratio"),
    ("joint-mode", {"joints.0.mode": "multiturn"}, "joints[0] (r_sho_pitch).mode: 'multiturn' is not one of"),
    ("gains-typo", {"joints.0.gains": {"p": 800, "i": 0, "d": 0, "ff": 1}},
     "joints[0] (r_sho_pitch).gains.ff: unknown key"),
    ("gains-range", {"joints.0.gains": {"p": 99999, "i": 0, "d": 0}},
     "joints[0] (r_sho_pitch).gains.p: 99999 is out of range [0, 16383]"),
    ("standing-typo", {"standing_pose.l_kne": 40}, "standing_pose.l_kne: no hinge or slide joint 'l_kne'"),
    ("standing-range", {"standing_pose.l_knee": 400},
     "standing_pose.l_knee: 400 deg outside the joint's limits"),
    ("validation-typo", {"validation.tracking_max_dg": 3},
     "validation.tracking_max_dg: unknown key (did you mean 'tracking_max_deg'?"),
    ("validation-range", {"validation.tracking_max_deg": -1},
     "validation.tracking_max_deg: -1 deg is out of range"),
    ("validation-soft", {"validation.soft_checks": ["saturaton"]},
     "validation.soft_checks[0]: 'saturaton' is not a check (did you mean 'saturation'?)"),
    ("camera-typo", {"validation.camera": {"azimut": 90}}, "validation.camera.azimut: unknown key"),
    ("camera-range", {"validation.camera": {"elevation": 100}},
     "validation.camera.elevation: 100 deg is out of"),
    ("monitoring-typo", {"monitoring.temperatur_abort_c": 40},
     "monitoring.temperatur_abort_c: unknown key (did you mean 'temperature_abort_c'?"),
    ("monitoring-range", {"monitoring.temperature_abort_c": 400},
     "monitoring.temperature_abort_c: 400 C is out of range"),
    ("coupling-typo", {"couplings": [{**COUPLED, "matrx": 1}]}, "couplings[0].matrx: unknown key"),
    ("coupling-singular", {"couplings": [{**COUPLED, "servo_from_joint": [[1.0, 2.0], [2.0, 4.0]]}]},
     "couplings[0].servo_from_joint: singular matrix"),
    ("coupling-partner", {"couplings": [{**COUPLED, "joints": ["head_pan", "neck_roll"]}]},
     "couplings[0].joints[1]: 'neck_roll' is not a joint of this robot"),
    ("calibration-path", {"calibration": 5}, "calibration: expected a non-empty string, got 5"),
]


def _run_robot(tmp_path: Path, raw: dict, capsys) -> tuple[int, list[str]]:
    rc = main(["robot", str(write_robot(tmp_path, raw))])
    err = capsys.readouterr().err
    return rc, [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize("edits, expected", [c[1:] for c in ROBOT_CASES], ids=[c[0] for c in ROBOT_CASES])
def test_robot_yaml_sections(tmp_path, capsys, edits, expected):
    raw = op3_raw()
    for key, value in edits.items():
        _set(raw, key, copy.deepcopy(value))
    rc, lines = _run_robot(tmp_path, raw, capsys)
    assert rc == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error: robot.yaml: "), lines
    assert expected in lines[0], lines[0]


def test_the_unedited_file_loads(tmp_path, capsys):
    """The cases above fail because of their edit, not because the copy is broken."""
    assert main(["robot", str(write_robot(tmp_path, op3_raw()))]) == 0, capsys.readouterr().err


@pytest.mark.parametrize(
    "entry, expected",
    [
        ({"zero_ofset": 1.0}, "joints.r_sho_pitch.zero_ofset: unknown key (did you mean 'zero_offset'?"),
        ({"zero_offset": 1.0, "direction": 2}, "joints.r_sho_pitch.direction: 2 is not one of 1, -1"),
        ({"zero_offset": 75.0}, "joints.r_sho_pitch.zero_offset 75 deg is 75.0 deg from the YAML's 0 deg, "
                                "beyond max_calibration_offset 30 deg"),
        ({"zero_offset": 1.0e9}, "joints.r_sho_pitch.zero_offset: 1000000000.0 deg is out of range"),
    ],
    ids=["typo", "direction", "beyond-bound", "range"],
)
def test_calibration_file(tmp_path, capsys, entry, expected):
    (tmp_path / "cal.yaml").write_text(yaml.safe_dump({"robot": "op3", "joints": {"r_sho_pitch": entry}}))
    raw = op3_raw()
    raw["calibration"] = "cal.yaml"
    rc, lines = _run_robot(tmp_path, raw, capsys)
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert expected in lines[0], lines[0]


def test_calibration_file_top_level_typo(tmp_path, capsys):
    (tmp_path / "cal.yaml").write_text("robot: op3\njoint: {r_sho_pitch: {zero_offset: 1}}\n")
    raw = op3_raw()
    raw["calibration"] = "cal.yaml"
    rc, lines = _run_robot(tmp_path, raw, capsys)
    assert rc == 2 and len(lines) == 1 and "cal.yaml: 2 problems: " in lines[0], lines
    assert "joint: unknown key (did you mean 'joints'?" in lines[0]


VRM = (Path(__file__).resolve().parents[1] / "configs" / "skeletons" / "vrm_twh.yaml").read_text()


@pytest.mark.parametrize(
    "text, expected",
    [
        (VRM + "tpos: {}\n", "tpos: unknown key (did you mean 'tpose'?"),
        (VRM + "tpose: {b_root: [0, 0, 900]}\n", "tpose.b_root[2]: 900 is out of range [-360.0, 360.0]"),
        (VRM.replace("{joints: [b_root], align: rest}", "{joints: [b_root], algin: rest}"),
         "bones.hips.algin: unknown key (did you mean 'align'?"),
    ],
    ids=["top-typo", "tpose-range", "bone-typo"],
)
def test_vrm_mapping(tmp_path, capsys, text, expected):
    bvh = shared_path("genea2023", "twh_sample1.bvh")
    mapping = tmp_path / "vrm_x.yaml"
    mapping.write_text(text)
    rc = main(["avatar", str(bvh), "--skeleton", str(mapping), "--port", "9"])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert expected in lines[0], lines[0]
