"""The project's OP3 MJCF against MuJoCo Menagerie's robotis_op3 (the reference copy in ../shared/data).

Menagerie's file references visual meshes that are not in the reference copy, so the test strips the
``class="visual"`` geoms (and their meshes) and loads the rest. Body frames must agree within 1 mm and
1e-6 in orientation in the zero pose and in random poses inside the YAML limits; joint axes, masses
and inertias must be the same numbers.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import embody  # noqa: F401  (MUJOCO_GL before mujoco)
from embody.robot import load_robot

mujoco = pytest.importorskip("mujoco")


def _reference_model(shared_path) -> mujoco.MjModel:
    ref = shared_path("robots", "robotis_op3", "op3.xml")
    root = ET.parse(ref).getroot()
    root.find("compiler").set("meshdir", str(ref.parent / "assets"))
    asset = root.find("asset")
    for mesh in list(asset.findall("mesh")):
        if "/" not in mesh.get("file"):  # visual meshes live directly in assets/, absent here
            asset.remove(mesh)
    for parent in root.iter():
        for geom in list(parent.findall("geom")):
            if geom.get("class") == "visual":
                parent.remove(geom)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


@pytest.fixture
def models(shared_file):
    spec = load_robot("op3")
    return spec, mujoco.MjModel.from_xml_path(str(spec.mjcf)), _reference_model(shared_file)


def _frames(model, data, names):
    mujoco.mj_kinematics(model, data)
    ids = [model.body(n).id for n in names]
    return data.xpos[ids].copy(), data.xmat[ids].reshape(-1, 3, 3).copy()


def test_same_bodies_joints_axes_and_inertia(models):
    _, ours, ref = models
    names = [ours.body(i).name for i in range(ours.nbody)]
    assert sorted(names) == sorted(ref.body(i).name for i in range(ref.nbody))
    for name in names[1:]:
        np.testing.assert_allclose(ours.body(name).mass, ref.body(name).mass, rtol=1e-6)
        np.testing.assert_allclose(ours.body(name).inertia, ref.body(name).inertia, rtol=1e-5)
        np.testing.assert_allclose(ours.body(name).ipos, ref.body(name).ipos, atol=1e-6)
    hinges = [ours.joint(j).name for j in range(ours.njnt) if ours.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == 20
    for name in hinges:
        np.testing.assert_array_equal(ours.joint(name).axis, ref.joint(name).axis)
        assert ours.body(ours.joint(name).bodyid[0]).name == ref.body(ref.joint(name).bodyid[0]).name


def test_body_frames_match_in_zero_and_random_poses(models):
    spec, ours, ref = models
    d_ours, d_ref = mujoco.MjData(ours), mujoco.MjData(ref)
    names = [ours.body(i).name for i in range(1, ours.nbody)]
    rng = np.random.default_rng(7)
    poses = [np.zeros(len(spec.joints))] + [rng.uniform(spec.lower, spec.upper) for _ in range(150)]
    worst_pos = worst_rot = 0.0
    for q in poses:
        for d, m in ((d_ours, ours), (d_ref, ref)):
            d.qpos[:] = 0
            d.qpos[3] = 1.0
            for name, value in zip(spec.joint_names, q, strict=True):
                d.qpos[m.joint(name).qposadr[0]] = value
        p1, r1 = _frames(ours, d_ours, names)
        p2, r2 = _frames(ref, d_ref, names)
        worst_pos = max(worst_pos, float(np.abs(np.linalg.norm(p1 - p2, axis=1)).max()))
        worst_rot = max(worst_rot, float(np.abs(r1 - r2).max()))
    assert worst_pos <= 1e-3, f"body frames differ by {worst_pos * 1000:.3f} mm"
    assert worst_rot <= 1e-6
