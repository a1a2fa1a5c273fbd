"""Helpers for tests that edit a shipped robot file: its YAML as a dict (with the MJCF path made
absolute, so the copy loads from any folder) and writing a variant of it."""

from __future__ import annotations

from pathlib import Path

import yaml

from embody.robot import ROBOTS_DIR

OP3_YAML = ROBOTS_DIR / "op3.yaml"


def op3_raw() -> dict:
    raw = yaml.safe_load(OP3_YAML.read_text())
    raw["mjcf"] = str((OP3_YAML.parent / raw["mjcf"]).resolve())
    return raw


def two_bus_op3_raw() -> dict:
    """The OP3 with arms and head on adapter `upper`, legs on `legs` (/dev/ttyUSB1), the legs' ids
    restarting at 1: the robot-on-two-buses fixture of the bus, stream and bring-up tests."""
    raw = op3_raw()
    bus = raw.pop("bus")
    raw["buses"] = {"upper": dict(bus), "legs": dict(bus, port="/dev/ttyUSB1")}
    leg_id = 1
    for j in raw["joints"]:
        if any(k in j["name"] for k in ("hip", "knee", "ank")):
            j["bus"], j["id"] = "legs", leg_id
            leg_id += 1
        else:
            j["bus"] = "upper"
    return raw


def write_robot(tmp_path: Path, raw: dict, name: str = "robot.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path
