"""A RobotSpec's MJCF as a simulation: floor for floating bases, joint/actuator maps, a settled start.

The robot MJCF stays a pure robot description (no floor, lights or cameras); this module adds what a
simulation needs with ``mujoco.MjSpec``, so the same code serves the project's own models and
Menagerie's (``mjcf: menagerie:robotis_op3/op3.xml`` with ``MENAGERIE_ROOT`` set).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from embody.robot import RobotSpec, RobotSpecError, factory_gains

FLOOR = "embody_floor"


@dataclass
class SimModel:
    """A compiled model plus the index maps validation and rendering need, in the spec's joint order."""

    spec: RobotSpec
    model: mujoco.MjModel
    qpos_adr: np.ndarray  # (n,) qpos address of each spec joint
    dof_adr: np.ndarray  # (n,) dof address of each spec joint
    actuator: np.ndarray  # (n,) actuator id driving each spec joint, -1 if none
    floor_geom: int  # -1 for a fixed base
    root_body: int  # the body carrying the free joint (or the first robot body)
    parent: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, int))
    #: (n,) seconds: the steady ramp lag of each joint's pure-P position loop, ``b / kp`` (velocity
    #: coefficient over stiffness, so the loop sits ``lag * v`` behind a target moving at ``v``); 0 where
    #: the joint has no affine position actuator.
    loop_lag: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def floating(self) -> bool:
        return self.spec.base == "floating"


def build(spec: RobotSpec, *, timestep: float | None = None, visual: bool = False,
          decorate: Callable[[mujoco.MjSpec], None] | None = None) -> SimModel:
    """Compile ``spec.mjcf`` for simulation. ``visual`` adds lights, a sky and a floor colour for rendering;
    ``decorate`` may add more for the eye (meshes without contacts) before the model compiles."""
    mspec = mujoco.MjSpec.from_file(str(spec.mjcf))
    if timestep is not None:
        mspec.option.timestep = float(timestep)
    if spec.base == "floating":
        floor = mspec.worldbody.add_geom()
        floor.name = FLOOR
        floor.type = mujoco.mjtGeom.mjGEOM_PLANE
        floor.size = [5.0, 5.0, 0.05]
        floor.rgba = [0.78, 0.80, 0.83, 1.0]
        floor.group = 0  # drawn whichever geom groups a renderer shows (the MJCF's default may be 3)
        floor.contype = 1
        floor.conaffinity = 1
    if visual and spec.base == "fixed":
        # A table top under a fixed-base robot, for the eye only (no contacts).
        model0 = mspec.compile()
        data0 = mujoco.MjData(model0)
        mujoco.mj_kinematics(model0, data0)
        table = mspec.worldbody.add_geom()
        table.name = FLOOR + "_visual"
        table.type = mujoco.mjtGeom.mjGEOM_PLANE
        table.size = [5.0, 5.0, 0.05]
        table.pos = [0.0, 0.0, _lowest_point(model0, data0, exclude=-1)]
        table.rgba = [0.78, 0.80, 0.83, 1.0]
        table.group = 0
        table.contype = 0
        table.conaffinity = 0
    if visual:
        light = mspec.worldbody.add_light()
        light.pos = [0.6, -0.8, 1.6]
        light.dir = [-0.35, 0.5, -0.8]
        light.castshadow = False
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL  # the whole floor lit, not a spot on it
        light2 = mspec.worldbody.add_light()
        light2.pos = [-0.5, 0.6, 1.5]
        light2.dir = [0.3, -0.4, -0.8]
        light2.castshadow = False
        light2.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light2.diffuse = [0.35, 0.35, 0.35]
        sky = mspec.add_texture()
        sky.name = "embody_sky"
        sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
        sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
        sky.rgb1 = [0.93, 0.95, 0.98]
        sky.rgb2 = [0.62, 0.68, 0.76]
        sky.width = sky.height = 256
    if decorate is not None:
        decorate(mspec)
    _add_missing_actuators(spec, mspec)
    model = mspec.compile()
    if _exclude_world_children(mspec, model):
        model = mspec.compile()
    _check_position_actuators(spec, model)
    apply_gains(spec, model)
    return index(spec, model)


def _check_position_actuators(spec: RobotSpec, model: mujoco.MjModel) -> None:
    """Every driven joint's actuator must be a position servo (affine bias -kp q): validation sends it
    joint angles, which a ``<motor>`` (torque) actuator would take as newton-metres."""
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            continue
        jname = model.joint(int(model.actuator_trnid[a, 0])).name
        if jname not in spec.joint_names:
            continue
        affine = int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        if not affine or not model.actuator_biasprm[a, 1] < 0:
            raise RobotSpecError(
                f"{spec.mjcf.name}: actuator {model.actuator(a).name or a!r} on joint {jname} is not a "
                "position servo (a <motor> takes torques, validation sends angles): write it as "
                "<position kp=...>")


def apply_gains(spec: RobotSpec, model: mujoco.MjModel) -> None:
    """The servos' P gains in the MJCF's position actuators (the servo loop's stiffness is linear in P).

    A joint's stiffness is the sum over the servos that drive it of P x (servo turns per joint turn)^2
    (``RobotSpec.transmission``). The MJCF's kp stand for the YAML's gains (the model's factory gains
    where the YAML gives none); with ``validation.kp_per_p_gain`` set they are checked against them (a
    mismatch names both values), and a ``--gains`` override scales each kp by the ratio of the
    override's stiffness to the YAML's, so validation sees the loop the streamer will write."""
    if spec.gains_override is None and spec.validation.kp_per_p_gain is None:
        return
    joint_act = {}
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT):
            joint_act.setdefault(int(model.actuator_trnid[a, 0]), a)
    reflect = spec.transmission.matrix ** 2  # (servo, joint)

    def p_of(gains, j) -> float:
        g = gains if gains is not None else factory_gains(j.model, spec.bus.protocol)
        return float(g[0]) if g is not None else math.nan

    p_yaml = np.array([p_of(None if j.gains is None else j.gains.as_tuple(), j) for j in spec.joints])
    p_now = np.array([p_of(spec.effective_gains(j), j) for j in spec.joints])
    factor = spec.validation.kp_per_p_gain
    for i, j in enumerate(spec.joints):
        a = joint_act.get(model.joint(j.name).id, -1)
        if a < 0 or int(model.actuator_biastype[a]) != int(mujoco.mjtBias.mjBIAS_AFFINE):
            continue
        kp = float(model.actuator_gainprm[a, 0])
        ref = float(reflect[:, i] @ p_yaml)
        if factor is not None and j.gains is not None:
            want = factor * ref
            if not math.isclose(kp, want, rel_tol=0.01):
                raise RobotSpecError(
                    f"{spec.path.name}: joints[{i}] ({j.name}).gains: P {j.gains.p} x kp_per_p_gain "
                    f"{factor:g} through the transmission is kp {want:.4g} N m/rad, but the MJCF's actuator "
                    f"{model.actuator(a).name!r} has kp {kp:.4g}: make them agree")
        scale = float(reflect[:, i] @ p_now) / ref if ref > 0 else 1.0
        if np.isfinite(scale) and scale != 1.0:
            model.actuator_gainprm[a, 0] *= scale
            model.actuator_biasprm[a, 1] *= scale


def _exclude_world_children(mspec: mujoco.MjSpec, model: mujoco.MjModel) -> bool:
    """MuJoCo never filters contacts with the world's children; a URDF's fixed base link is fused into
    the world, so its first jointed link would collide with it at the joint. Exclude those pairs."""
    added = False
    for b in range(1, model.nbody):
        if model.body_parentid[b] == 0 and model.body_jntnum[b] > 0 and model.body_geomnum[0] > 0:
            free = any(int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
                       for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]))
            if free:
                continue
            ex = mspec.add_exclude()
            ex.bodyname1 = "world"
            ex.bodyname2 = model.body(b).name
            added = True
    return added


def _add_missing_actuators(spec: RobotSpec, mspec: mujoco.MjSpec) -> None:
    """A URDF (or a bare MJCF) has no actuators: give each spec joint without one a position servo.

    Stiffness ``validation.default_kp`` (N m/rad, default 10) with critical damping from the joint's
    reflected inertia; the MJCF's own actuators, where present, are always used instead.
    """
    driven = {a.target for a in mspec.actuators
              if int(a.trntype) == int(mujoco.mjtTrn.mjTRN_JOINT)}
    kp = spec.validation.default_kp
    for j in spec.joints:
        if j.name in driven:
            continue
        act = mspec.add_actuator()
        act.name = f"{j.name}_embody_servo"
        act.target = j.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=kp, dampratio=1.0, inheritrange=False)
        act.ctrlrange = [j.lower, j.upper]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


def index(spec: RobotSpec, model: mujoco.MjModel) -> SimModel:
    """Joint, dof and actuator addresses of the spec's joints in ``model``."""
    qpos_adr, dof_adr, act = [], [], []
    joint_to_act = {}
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT):
            joint_to_act.setdefault(int(model.actuator_trnid[a, 0]), a)
    for j in spec.joints:
        jid = model.joint(j.name).id
        qpos_adr.append(model.jnt_qposadr[jid])
        dof_adr.append(model.jnt_dofadr[jid])
        act.append(joint_to_act.get(jid, -1))
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
    lag = np.array([_loop_lag(model, a, model.jnt_dofadr[model.joint(j.name).id]) for j, a
                    in zip(spec.joints, act, strict=True)])
    free = [j for j in range(model.njnt) if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)]
    root = int(model.jnt_bodyid[free[0]]) if free else int(np.argmax(model.body_parentid == 0))
    return SimModel(
        spec=spec,
        model=model,
        qpos_adr=np.asarray(qpos_adr, dtype=int),
        dof_adr=np.asarray(dof_adr, dtype=int),
        actuator=np.asarray(act, dtype=int),
        floor_geom=int(floor),
        root_body=root,
        parent=np.asarray(model.body_parentid, dtype=int),
        loop_lag=lag,
    )


def _loop_lag(model: mujoco.MjModel, act: int, dof: int) -> float:
    """``b / kp`` of a position servo: joint damping (the motor's back-EMF) plus the actuator's own kv,
    over its stiffness. 0 for no actuator or one that is not a fixed-gain affine position loop."""
    if act < 0 or int(model.actuator_gaintype[act]) != int(mujoco.mjtGain.mjGAIN_FIXED) \
            or int(model.actuator_biastype[act]) != int(mujoco.mjtBias.mjBIAS_AFFINE):
        return 0.0
    kp = float(model.actuator_gainprm[act, 0])
    if kp <= 0:
        return 0.0
    b = float(model.dof_damping[dof]) - float(model.actuator_biasprm[act, 2])
    return max(b, 0.0) / kp


def initial_state(sim: SimModel, q: np.ndarray) -> mujoco.MjData:
    """Data at joint positions ``q`` (spec order); a floating base is set down with its soles on the floor."""
    m = sim.model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[sim.qpos_adr] = q
    if sim.floating:
        free = [j for j in range(m.njnt) if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)][0]
        adr = m.jnt_qposadr[free]
        d.qpos[adr : adr + 3] = [0.0, 0.0, 1.0]
        d.qpos[adr + 3 : adr + 7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(m, d)
        d.qpos[adr + 2] -= _lowest_point(m, d, exclude=sim.floor_geom) - 0.0002
    ctrl_targets(sim, d, q)
    mujoco.mj_forward(m, d)
    return d


def ctrl_targets(sim: SimModel, d: mujoco.MjData, q: np.ndarray) -> None:
    """Set the position actuators of the spec's joints to ``q``."""
    has = sim.actuator >= 0
    d.ctrl[sim.actuator[has]] = np.asarray(q)[has]


def _lowest_point(m: mujoco.MjModel, d: mujoco.MjData, exclude: int) -> float:
    """World z of the lowest point of any collision geom (boxes exactly, others by bounding sphere)."""
    low = np.inf
    for g in range(m.ngeom):
        if g == exclude or (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0):
            continue
        t = int(m.geom_type[g])
        if t == int(mujoco.mjtGeom.mjGEOM_BOX):
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3) * m.geom_size[g]
            z = d.geom_xpos[g][2] + (corners @ d.geom_xmat[g].reshape(3, 3).T)[:, 2].min()
        elif t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
            z = d.geom_xpos[g][2] - abs(axis[2]) * m.geom_size[g][1] - m.geom_size[g][0]
        elif t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            z = d.geom_xpos[g][2] - m.geom_size[g][0]
        else:
            z = d.geom_xpos[g][2] - m.geom_rbound[g]
        low = min(low, z)
    return float(low)
