"""ToddlerBot, the third shipped robot: its YAML, its project MJCF against upstream's, retarget + validate,
and the emulated bus.

The project MJCF (configs/robots/toddlerbot/toddlerbot.xml) collapses upstream's transmissions (drive
gears, four-bar linkages, the waist differential) onto one hinge per degree of freedom. The frame test
loads upstream's toddlerbot.xml from ../shared/data (its mesh geoms stripped: the meshes are not in the
reference copy) and checks that every body of the project model sits where upstream's does, at the zero
pose and in random poses, when upstream's driven joints take the project joints' angles.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler
import numpy as np
import pytest
from conftest import shared_path

import embody  # noqa: F401  (MUJOCO_GL before mujoco)
from embody.robot import load_robot
from embody.servo import tables as T

mujoco = pytest.importorskip("mujoco")

LEGS = [f"{s}_{j}" for s in ("left", "right")
        for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ank_roll", "ank_pitch")]
#: project body -> upstream body (toddlerbot.xml)
UPSTREAM_BODY = {
    "torso": "torso", "neck_yaw_link": "neck_yaw_link_v2", "head": "head", "waist_yaw_link": "waist_gears",
    "waist_link": "waist_link",
    "left_hip_pitch_link": "2xc430", "left_hip_roll_link": "hip_yaw_link",
    "left_hip_yaw_link": "left_hip_pitch_link", "left_knee_link": "left_calf_link",
    "left_ank_pitch_link": "left_ank_pitch_link", "left_ank_roll_link": "ank_roll_link",
    "right_hip_pitch_link": "2xc430_2", "right_hip_roll_link": "hip_yaw_link_2",
    "right_hip_yaw_link": "right_hip_pitch_link", "right_knee_link": "right_calf_link",
    "right_ank_pitch_link": "right_ank_pitch_link", "right_ank_roll_link": "ank_roll_link_2",
    "left_sho_pitch_link": "sho_pitch_link", "left_sho_roll_link": "2xl430_gears",
    "left_sho_yaw_link": "spur_1m_24t_driven", "left_elbow_roll_link": "2xl430_gears_2",
    "left_elbow_yaw_link": "spur_1m_24t_driven_2", "left_wrist_pitch_link": "2xl430_gears_3",
    "left_wrist_roll_link": "hand",
    "right_sho_pitch_link": "sho_pitch_link_2", "right_sho_roll_link": "2xl430_gears_4",
    "right_sho_yaw_link": "spur_1m_24t_driven_4", "right_elbow_roll_link": "2xl430_gears_5",
    "right_elbow_yaw_link": "spur_1m_24t_driven_5", "right_wrist_pitch_link": "2xl430_gears_6",
    "right_wrist_roll_link": "hand_2",
}
#: project joint -> upstream joint that turns the same link (upstream's driven joint for gears)
_DRIVEN = {"neck_yaw", "left_hip_yaw", "right_hip_yaw", "left_sho_yaw", "right_sho_yaw", "left_elbow_yaw",
           "right_elbow_yaw", "left_wrist_pitch", "right_wrist_pitch"}


def _upstream_joint(name: str) -> str:
    return f"{name}_driven" if name in _DRIVEN else name


@pytest.fixture(scope="module")
def spec():
    return load_robot("toddlerbot")


@pytest.fixture(scope="module")
def model(spec):
    return mujoco.MjModel.from_xml_path(str(spec.mjcf))


def test_loads_with_30_joints_on_upstream_ids(spec):
    assert len(spec.joints) == 30
    assert [j.servo_id for j in spec.joints] == list(range(30))
    assert (spec.bus.protocol, spec.bus.baudrate) == (2.0, 2_000_000)
    assert spec.base == "floating"
    assert sorted(spec.standing_pose) == sorted(LEGS)
    driven = set(spec.joint_names) - set(spec.standing_pose)
    assert {"neck_yaw", "neck_pitch", "waist_roll", "waist_yaw"} <= driven
    assert len([n for n in driven if n.startswith("left_")]) == 7  # 7-DOF arm with wrist


def test_every_joint_has_a_position_actuator_at_its_range(spec, model):
    assert model.nu == 30
    by_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)
                if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)}
    for j in spec.joints:
        jid = model.joint(j.name).id
        assert jid in by_joint, f"{j.name} has no actuator"
        a = by_joint[jid]
        kp = model.actuator_gainprm[a, 0]
        assert int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
        assert int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        assert kp > 0 and model.actuator_biasprm[a, 1] == pytest.approx(-kp), f"{j.name}: no position servo"
        assert np.allclose(model.actuator_ctrlrange[a], model.jnt_range[jid]), j.name
        assert model.actuator_forcelimited[a] and model.actuator_forcerange[a, 1] > 0, j.name
        assert j.lower >= model.jnt_range[jid, 0] - 1e-6 and j.upper <= model.jnt_range[jid, 1] + 1e-6


def test_collision_geoms_where_validation_looks(model):
    """A body without a colliding geom is invisible to validation's self-collision check."""
    bodies = ["torso", "head", "waist_link", "left_hip_yaw_link", "right_hip_yaw_link"]
    for s in ("left", "right"):
        bodies += [f"{s}_{b}_link" for b in ("sho_roll", "sho_yaw", "elbow_roll", "elbow_yaw", "wrist_pitch",
                                               "wrist_roll")]
    for b in bodies:
        bid = model.body(b).id
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid
                 and (model.geom_contype[g] or model.geom_conaffinity[g])]
        assert geoms, f"{b} has no collision geom"


def _upstream_model() -> mujoco.MjModel:
    src = shared_path("robots", "toddlerbot", "toddlerbot.xml")
    root = ET.parse(src).getroot()
    root.remove(root.find("asset"))
    for parent in root.iter():
        for geom in list(parent.findall("geom")):
            if geom.get("type") == "mesh":
                parent.remove(geom)
    for tag in ("contact", "keyframe", "actuator"):  # floor pairs (no floor here), 63-dof key, motors
        el = root.find(tag)
        if el is not None:
            root.remove(el)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def test_body_frames_and_mass_match_upstream(spec, model):
    ref = _upstream_model()
    assert model.body_subtreemass[1] == pytest.approx(ref.body_subtreemass[1], rel=1e-6)
    d, dr = mujoco.MjData(model), mujoco.MjData(ref)
    rng = np.random.default_rng(14)
    for trial in range(6):
        q = np.zeros(len(spec.joints)) if trial == 0 else rng.uniform(spec.lower, spec.upper)
        d.qpos[:] = 0
        dr.qpos[:] = 0
        for j, v in zip(spec.joints, q, strict=True):
            d.qpos[model.jnt_qposadr[model.joint(j.name).id]] = v
            dr.qpos[ref.jnt_qposadr[ref.joint(_upstream_joint(j.name)).id]] = v
        d.qpos[3], dr.qpos[3] = 1.0, 1.0
        mujoco.mj_kinematics(model, d)
        mujoco.mj_kinematics(ref, dr)
        for ours, theirs in UPSTREAM_BODY.items():
            a, b = model.body(ours).id, ref.body(theirs).id
            where = f"{ours} vs upstream {theirs} (pose {trial})"
            assert np.linalg.norm(d.xpos[a] - dr.xpos[b]) < 1e-3, where
            assert np.abs(d.xmat[a] - dr.xmat[b]).max() < 1e-5, where


@pytest.mark.slow
def test_welcome_retargets_and_passes_validation(spec):
    from embody.motion import read_bvh
    from retarget import retarget_motion
    from sim.validate import validate

    motion = read_bvh(shared_path("genea2023", "welcome.bvh"))
    traj, report = retarget_motion(motion, spec, source="welcome")
    assert traj.n_frames == 216
    hand = [report["terms"][t]["after_limits"]["direction_error_deg"]["mean"] for t in ("l_hand", "r_hand")]
    assert max(hand) < 2.0, hand
    result = validate(spec, traj)
    assert result.passed, [c.name for c in result.checks if c.hard and not c.passed]


@pytest.fixture
def _short_latency(monkeypatch):
    # as tests/test_sim_servos_sdk.py: 8 ms keeps a missing servo's timeout short on a loaded machine
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 8)


def _retry(fn, tries=5):
    for _ in range(tries - 1):
        out = fn()
        if out[1] == sdk.COMM_SUCCESS:
            return out
    return fn()


@pytest.mark.usefixtures("_short_latency")
def test_the_emulator_serves_all_30_servos(spec):
    from sim.servos import SimulatedBus

    with SimulatedBus.from_robot(spec) as bus:
        port = sdk.PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(spec.bus.baudrate)
        ph = sdk.PacketHandler(2.0)
        try:
            for j in spec.joints:
                number, res, err = _retry(lambda i=j.servo_id: ph.ping(port, i))
                assert (number, res, err) == (T.model_number(j.model, 2.0), sdk.COMM_SUCCESS, 0), j.name
            _, res, _ = ph.ping(port, 30)
            assert res == sdk.COMM_RX_TIMEOUT
        finally:
            port.closePort()


@pytest.mark.slow
def test_the_7dof_arm_copies_the_upper_arm_where_the_op3_cannot():
    """Four joints to the wrist match hand and elbow together; the OP3's three trade the elbow away
    (text2motion_happy's first 3 s, after the limits: ToddlerBot hand 1.0 deg, upper arm 3.1; OP3 0.3 and
    39.9; the whole clip: 0.9 and 3.9, 0.3 and 47.5)."""
    from embody.motion import read_bvh
    from retarget import retarget_motion

    motion = read_bvh(shared_path("genea2023", "text2motion_happy.bvh")).slice(0, 90)
    out = {}
    for robot in ("toddlerbot", "op3"):
        _, report = retarget_motion(motion, load_robot(robot), source="text2motion_happy")
        t = report["terms"]
        out[robot] = {k: (t[f"l_{k}"]["after_limits"]["direction_error_deg"]["mean"]
                          + t[f"r_{k}"]["after_limits"]["direction_error_deg"]["mean"]) / 2
                      for k in ("hand", "upper_arm")}
    assert out["toddlerbot"]["hand"] < 3.0
    assert out["toddlerbot"]["upper_arm"] < out["op3"]["upper_arm"] - 15.0, out
