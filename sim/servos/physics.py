"""``--physics``: the servos' shafts are joints of a MuJoCo simulation of the robot.

Each servo's profile output (what the firmware's trajectory generator asks for, Position_Trajectory)
becomes the control of the MJCF position actuator on its joint, led by the velocity feedforward the way
validation's replay models it (``sim.replay``: ``kp (target - q) + k_ff v = kp (target + lead v - q)``
with ``lead = share * b / kp``, ``share`` from the servo's Feedforward_1st_Gain through
:meth:`SimServo.feedforward_share`, ``b / kp`` the loop lag ``sim.model`` computes from the MJCF; the
force limit still clips the sum, as the PWM limit does). The control is set at every physics step from
the profile at that instant (the time-based profile's desired position and velocity), not once per
bus poll, through the robot's servo convention
``servo_angle = direction * joint_angle + zero_offset``; after stepping, the joint angle becomes the
servo's shaft angle, so Present_Position/Velocity/Current report what the simulated robot did (a
blocked joint stalls, draws current and can trip the overload shutdown). Torque off makes the actuator
limp (gain 0). A floating base is pinned where it starts: the emulator drives gestures, not balance.

The simulation runs in real time, stepped lazily up to the bus clock whenever the server looks at
the bus; at most ``MAX_CATCH_UP`` seconds are simulated at once (a stalled server skips time rather than
freezing while it catches up).
"""

from __future__ import annotations

import numpy as np

from embody.errors import EmbodyError

MAX_CATCH_UP = 0.1  # s


class PhysicsError(EmbodyError, ValueError):
    """The robot's MJCF cannot drive the emulated servos (exit 2)."""


class Physics:
    def __init__(self, spec, bus) -> None:
        import mujoco

        import embody  # noqa: F401  (headless MUJOCO_GL default before mujoco loads)

        self.mujoco = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_path(str(spec.mjcf))
        except ValueError as exc:
            raise PhysicsError(f"{spec.mjcf}: MuJoCo cannot load it: {str(exc).splitlines()[0]}") from None
        self.data = mujoco.MjData(self.model)
        from sim.model import _loop_lag  # the replay's loop model: one definition of b / kp

        self.links = []  # (servo, qpos adr, dof adr, actuator id, gear ratio, zero_offset)
        self.loop_lag: dict[int, float] = {}  # servo id -> b / kp, s
        # Coupled joints (embody.transmission): their servo angles map to joint angles as a group.
        tr = spec.transmission
        present = {j.servo_id: bus.servos[j.servo_id].angle for j in spec.joints if j.servo_id in bus.servos}
        q0 = tr.to_joint(np.array([present.get(j.servo_id, s_rest) for j, s_rest in
                                   zip(spec.joints, tr.to_servo(spec.rest), strict=True)]))
        self.groups = []  # (link indices, joint-from-servo block, servo zero offsets, servo-from-joint block)
        for g in tr.groups:
            if len(g) > 1 and all(spec.joints[i].servo_id in bus.servos for i in g):
                sub = np.ix_(g, g)
                self.groups.append(([spec.joints[i].servo_id for i in g], tr.inverse[sub], tr.offset[list(g)],
                                    tr.matrix[sub]))
        for k, j in enumerate(spec.joints):
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j.name)
            if jid < 0:
                raise PhysicsError(f"{spec.mjcf}: no joint {j.name!r} for servo {j.servo_id}")
            act = next((a for a in range(self.model.nu)
                        if self.model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                        and self.model.actuator_trnid[a, 0] == jid), -1)
            if act < 0:
                raise PhysicsError(f"{spec.mjcf}: joint {j.name!r} (servo {j.servo_id}) has no actuator")
            servo = bus.servos.get(j.servo_id)
            if servo is None:
                continue
            qadr, dadr = self.model.jnt_qposadr[jid], self.model.jnt_dofadr[jid]
            self.data.qpos[qadr] = (servo.angle - j.zero_offset) / j.gear_ratio if not j.coupled else q0[k]
            self.data.ctrl[act] = self.data.qpos[qadr]
            self.links.append((servo, qadr, dadr, act, j.gear_ratio, j.zero_offset))
            self.loop_lag[servo.id] = _loop_lag(self.model, act, dadr)
        self.gain = self.model.actuator_gainprm[:, 0].copy()
        self.bias = self.model.actuator_biasprm[:, :3].copy()
        mujoco.mj_forward(self.model, self.data)
        self.free = [int(self.model.jnt_qposadr[k]) for k in range(self.model.njnt)
                     if self.model.jnt_type[k] == mujoco.mjtJoint.mjJNT_FREE]
        self.free_dof = [int(self.model.jnt_dofadr[k]) for k in range(self.model.njnt)
                         if self.model.jnt_type[k] == mujoco.mjtJoint.mjJNT_FREE]
        self.base_qpos = [self.data.qpos[a: a + 7].copy() for a in self.free]
        self._by_id = {link[0].id: link for link in self.links}
        self.t = bus.clock()
        for servo, *_ in self.links:
            servo.external_angle = servo.angle
        self.steps = 0

    def sync(self, bus, now: float) -> None:
        """Advance the simulation to ``now`` with the servos' current commands."""
        dt = self.model.opt.timestep
        if now - self.t < dt:
            return
        if now - self.t > MAX_CATCH_UP:
            self.t = now - MAX_CATCH_UP
        m, d = self.model, self.data
        n = int((now - self.t) / dt)
        driven = []  # (servo, actuator, direction, zero, lead s): torque state and gains fixed per sync
        for servo, _qadr, _dadr, act, direction, zero in self.links:
            servo.advance(self.t)
            if not servo.torque or servo.watchdog_expired:  # limp
                m.actuator_gainprm[act, 0] = 0.0
                m.actuator_biasprm[act, :3] = 0.0
            else:
                m.actuator_gainprm[act, 0] = self.gain[act]
                m.actuator_biasprm[act, :3] = self.bias[act]
                driven.append((servo, act, direction, zero, servo.cfg()["ff"] * self.loop_lag[servo.id]))
        ctrl = d.ctrl
        for k in range(n):
            t_k = self.t + k * dt
            for servo, act, direction, zero, lead in driven:
                servo.advance(t_k)
                prof = servo._profile  # noqa: SLF001
                ctrl[act] = (prof.pos + lead * prof.vel - zero) / direction
            for ids, inv, off, _fwd in self.groups:  # a coupled group's targets: the exact inverse
                on = [i for i in ids if any(i == dv[0].id for dv in driven)]
                if len(on) == len(ids):
                    lead = {dv[0].id: dv[4] for dv in driven}
                    tgt = np.array([self._by_id[i][0]._profile.pos + lead[i] * self._by_id[i][0]._profile.vel  # noqa: SLF001
                                    for i in ids])
                    for i, q in zip(ids, inv @ (tgt - off), strict=True):
                        ctrl[self._by_id[i][3]] = q
            self.mujoco.mj_step(m, d)
            for adr, q0, dof in zip(self.free, self.base_qpos, self.free_dof, strict=True):
                d.qpos[adr: adr + 7] = q0
                d.qvel[dof: dof + 6] = 0.0
        self.steps += n
        self.t += n * dt
        for servo, qadr, _dadr, _act, direction, zero in self.links:
            servo.external_angle = float(direction * d.qpos[qadr] + zero)
        for ids, _inv, off, fwd in self.groups:
            q = np.array([d.qpos[self._by_id[i][1]] for i in ids])
            for i, a in zip(ids, fwd @ q + off, strict=True):
                self._by_id[i][0].external_angle = float(a)

    def joint_angles(self) -> np.ndarray:
        return np.array([self.data.qpos[qadr] for _, qadr, *_ in self.links])
