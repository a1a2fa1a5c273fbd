"""Replay a joint trajectory in MuJoCo the way the servos would receive it.

Targets are linearly interpolated between frames at every physics step (the model's own timestep);
joints held by the robot's standing pose get that pose whatever the trajectory says. A floating base is
first set down on the floor and held at the first frame for ``settle_s`` so it lands before replay.
The whole replay runs in ``mujoco.rollout`` (C++, no Python per step), which is what keeps 60 s of
motion well under a second.

Velocity feedforward (``lead``): the XM430's position loop can add ``Feedforward 1st Gain`` (register
90) times the profile's desired velocity to its PWM output. For a MuJoCo position actuator
``kp (target - q) + k_ff v`` equals ``kp (target + (k_ff / kp) v - q)``, so feedforward is modelled
exactly by leading each step's target by ``lead * v`` (``v`` = the interval's commanded velocity, what
a time-based profile of one frame gives); the force limit still applies to the sum, as the PWM limit
does on the servo.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from sim.model import SimModel, initial_state


@dataclass
class Replay:
    sim: SimModel
    fps: float
    commanded: np.ndarray  # (F, n) spec order, held joints replaced by the standing pose
    achieved: np.ndarray  # (F, n) joint positions at the frame times
    qpos: np.ndarray  # (F, nq) full state at the frame times (for rendering and kinematic checks)
    step_q: np.ndarray  # (S, n) joint positions after every step
    step_frame: np.ndarray  # (S,) the frame interval each step belongs to
    saturated: np.ndarray | None  # (S,) any actuator at its force limit, None when not measurable
    unstable_step: int | None  # first step with NaN/inf or runaway velocity
    timestep: float
    lead: np.ndarray | None = None  # (n,) s, velocity feedforward as a target lead (None: pure P)
    saturated_joints: np.ndarray | None = None  # (S, n) which spec joint's actuator is at its force limit

    @property
    def n_frames(self) -> int:
        return len(self.commanded)

    def commanded_qpos(self) -> np.ndarray:
        """(F, nq): the replay's qpos with the joints set to what was commanded (base as achieved)."""
        out = self.qpos.copy()
        out[:, self.sim.qpos_adr] = self.commanded
        return out


RUNAWAY_QVEL = 1e3  # rad/s or m/s: no servo-driven joint gets anywhere near this unless the sim diverged


def run(sim: SimModel, commanded: np.ndarray, fps: float, settle_s: float = 0.0,
        lead: np.ndarray | None = None) -> Replay:
    """Replay ``commanded`` (F, n); ``lead`` (n,) seconds of velocity feedforward per joint (see above)."""
    m = sim.model
    dt = float(m.opt.timestep)
    n_frames = len(commanded)
    d = initial_state(sim, commanded[0])
    spec_state = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec_state))
    n_settle = int(round(settle_s / dt))
    if n_settle:
        ctrl = np.tile(d.ctrl, (n_settle, 1))
        mujoco.mj_getState(m, d, state0, spec_state)
        states, _ = mujoco.rollout.rollout(m, d, state0[None], ctrl[None])
        settle_bad = _diverged(states[0], m.nq, m.nv, state0[0])
        mujoco.mj_setState(m, d, states[0, -1], spec_state)
        mujoco.mj_forward(m, d)
    else:
        settle_bad = np.zeros(0, dtype=bool)
    mujoco.mj_getState(m, d, state0, spec_state)

    # Step i runs from t_i = i*dt to t_i + dt with the target interpolated at t_i.
    duration = (n_frames - 1) / fps
    n_steps = max(int(round(duration / dt)), 0)
    t = np.arange(n_steps) * dt
    frame_pos = t * fps
    k0 = np.minimum(np.floor(frame_pos).astype(int), n_frames - 1)
    k1 = np.minimum(k0 + 1, n_frames - 1)
    w = (frame_pos - k0)[:, None]
    targets = commanded[k0] * (1 - w) + commanded[k1] * w
    if lead is not None and np.any(lead):
        targets = targets + np.asarray(lead)[None] * (commanded[k1] - commanded[k0]) * fps
    ctrl = np.tile(d.ctrl, (n_steps, 1))
    has = sim.actuator >= 0
    ctrl[:, sim.actuator[has]] = targets[:, has]

    nq, nv = m.nq, m.nv
    if n_steps:
        states, _ = mujoco.rollout.rollout(m, d, state0[None], ctrl[None])
        states = states[0]
    else:
        states = np.zeros((0, state0.size))
    step_qpos = states[:, 1 : 1 + nq]
    step_qvel = states[:, 1 + nq : 1 + nq + nv]

    # qpos at frame k: after round(k / fps / dt) steps (frame 0 is the settled start).
    after = np.minimum(np.round(np.arange(n_frames) / fps / dt).astype(int), n_steps)
    all_qpos = np.vstack([state0[1 : 1 + nq][None], step_qpos])
    qpos = all_qpos[after]
    saturated, saturated_joints = _saturation(sim, ctrl, step_qpos, step_qvel)
    bad = _diverged(states, nq, nv, state0[0])
    unstable = int(np.argmax(bad)) if bad.any() else None
    if settle_bad.any():
        unstable = 0
    return Replay(
        sim=sim,
        fps=fps,
        commanded=commanded,
        achieved=qpos[:, sim.qpos_adr],
        qpos=qpos,
        step_q=step_qpos[:, sim.qpos_adr],
        step_frame=np.minimum(k0 + 1, n_frames - 1),
        saturated=saturated,
        unstable_step=unstable,
        timestep=dt,
        lead=None if lead is None else np.asarray(lead, dtype=np.float64),
        saturated_joints=saturated_joints,
    )


def _diverged(states: np.ndarray, nq: int, nv: int, t0: float) -> np.ndarray:
    """Per step: NaN/inf, runaway velocity, or MuJoCo's automatic reset (time jumps back) after a blow-up."""
    if len(states) == 0:
        return np.zeros(0, dtype=bool)
    qpos, qvel, time = states[:, 1 : 1 + nq], states[:, 1 + nq : 1 + nq + nv], states[:, 0]
    bad = ~np.isfinite(qpos).all(axis=1) | ~np.isfinite(qvel).all(axis=1)
    bad |= (np.abs(np.nan_to_num(qvel, nan=np.inf)) > RUNAWAY_QVEL).any(axis=1)
    bad |= np.diff(np.concatenate([[t0], time])) <= 0
    return bad


def _saturation(sim: SimModel, ctrl: np.ndarray, qpos: np.ndarray,
                qvel: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per step: is any joint actuator's (affine) force at its force limit (S,), and which spec joint's
    actuator is (S, n)? (None, None) if not computable (an actuator of another kind, or no steps)."""
    m = sim.model
    acts = [a for a in range(m.nu) if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)]
    if not acts or len(ctrl) == 0:
        return None, None
    affine = (int(mujoco.mjtBias.mjBIAS_AFFINE), int(mujoco.mjtBias.mjBIAS_NONE))
    if any(int(m.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED)
           or int(m.actuator_biastype[a]) not in affine
           or int(m.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE) for a in acts):
        return None, None
    acts = np.array(acts)
    jid = m.actuator_trnid[acts, 0]
    gear = m.actuator_gear[acts, 0]
    length = qpos[:, m.jnt_qposadr[jid]] * gear
    velocity = qvel[:, m.jnt_dofadr[jid]] * gear
    c = ctrl[:, acts]
    limited = m.actuator_ctrllimited[acts].astype(bool)
    lo, hi = m.actuator_ctrlrange[acts, 0], m.actuator_ctrlrange[acts, 1]
    c = np.where(limited, np.clip(c, lo, hi), c)
    gain, bias = m.actuator_gainprm[acts, 0], m.actuator_biasprm[acts, :3]
    force = gain * c + bias[:, 0] + bias[:, 1] * length + bias[:, 2] * velocity
    flimited = m.actuator_forcelimited[acts].astype(bool)
    flo, fhi = m.actuator_forcerange[acts, 0], m.actuator_forcerange[acts, 1]
    at_limit = flimited & ((force <= flo * 0.999) | (force >= fhi * 0.999))
    per_joint = np.zeros((len(ctrl), len(sim.actuator)), dtype=bool)
    col = {int(a): k for k, a in enumerate(acts)}
    for j, a in enumerate(sim.actuator):
        if int(a) in col:
            per_joint[:, j] = at_limit[:, col[int(a)]]
    return at_limit.any(axis=1), per_joint
