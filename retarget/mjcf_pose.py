"""The robot's MJCF loaded for the retargeter's geometry (self-collision, centre of mass), with every
joint the mapping does not solve at its hold pose: one loader, so both see the same model and pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retarget.errors import RetargetError

_SLIDE, _HINGE = 2, 3


def load_at_hold(mjcf: str | Path, hold: dict[str, float]):
    """(MjModel, MjData) of ``mjcf`` with the scalar (hinge/slide) joints named in ``hold`` at their
    values; a model MuJoCo cannot load is one ``RetargetError`` naming the file."""
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_path(str(mjcf))
    except ValueError as exc:
        raise RetargetError(f"{mjcf}: cannot load the robot model ({str(exc).splitlines()[0]})") from None
    d = mujoco.MjData(m)
    for name, value in hold.items():
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid >= 0 and int(m.jnt_type[jid]) in (_HINGE, _SLIDE):
            d.qpos[m.jnt_qposadr[jid]] = value
    return m, d


def joint_addresses(m, joints: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(joint ids, qpos addresses, dof addresses) of the named joints of model ``m``, in that order."""
    import mujoco

    jids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints], dtype=np.int64)
    return jids, m.jnt_qposadr[jids].astype(np.int64), m.jnt_dofadr[jids].astype(np.int64)
