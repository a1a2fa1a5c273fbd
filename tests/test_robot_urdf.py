"""A lab's own robot straight from a URDF: no actuators in it, a fixed base fused into the world."""

from __future__ import annotations

import json

import numpy as np

from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory
from sim.model import build
from sim.validate import format_table, validate

URDF = """<robot name="arm">
  <link name="base"><inertial><origin xyz="0 0 0.05"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="upper"><inertial><origin xyz="0 0 0.1"/><mass value="0.2"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.02" length="0.2"/></geometry>
    </collision></link>
  <link name="fore"><inertial><origin xyz="0 0 0.08"/><mass value="0.1"/>
      <inertia ixx="0.0005" iyy="0.0005" izz="0.00005" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.015" length="0.16"/></geometry>
    </collision></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="2.5" velocity="5"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="2.3" effort="2.5" velocity="5"/></joint>
</robot>
"""

YAML = """name: arm
mjcf: arm.urdf
base: fixed
bus: {port: /dev/ttyUSB0, baudrate: 1000000, protocol: 2.0}
joint_defaults: {model: XL430-W250, max_velocity: 200, max_acceleration: 2000}
joints:
  - {name: shoulder, id: 1, limits: [-80, 80]}
  - {name: elbow, id: 2, limits: [0, 120], rest: 20}
"""


def _robot(tmp_path):
    (tmp_path / "arm.urdf").write_text(URDF)
    (tmp_path / "arm.yaml").write_text(YAML)
    return tmp_path / "arm.yaml"


def _wave(n=60):
    t = np.arange(n) / 30.0
    return np.stack([0.5 * np.sin(2 * np.pi * 0.5 * t), 0.35 + 0.3 * (1 - np.cos(2 * np.pi * 0.5 * t))], 1)


def test_urdf_robot_loads_and_is_checked_against_its_limits(tmp_path, capsys):
    path = _robot(tmp_path)
    assert main(["robot", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mjcf"].endswith("arm.urdf") and [j["name"] for j in out["joints"]] == ["shoulder", "elbow"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(YAML.replace("limits: [0, 120]", "limits: [0, 150]"))
    assert main(["robot", str(bad)]) == 2
    assert "joints[1] (elbow).limits: upper 150 deg outside MJCF range" in capsys.readouterr().err


def test_urdf_robot_gets_servos_and_validates(tmp_path):
    spec = load_robot(_robot(tmp_path))
    sim = build(spec)
    assert list(sim.actuator) == [0, 1] and sim.model.nu == 2  # added: the URDF has none
    report = validate(spec, Trajectory(spec.joint_names, _wave(), 30.0), sim=sim)
    assert report.passed, format_table(report)  # the first link is not stuck on the fused base link
    q = _wave()
    q[30:, 1] = np.radians(125)
    bad = validate(spec, Trajectory(spec.joint_names, q, 30.0), sim=sim)
    assert bad.check("limits_commanded").first_bad_frame == 30
