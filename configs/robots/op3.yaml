# ROBOTIS OP3: 20 x XM430-W350 on one Protocol 2.0 bus at 2 Mbps (ids as in ROBOTIS' OP3.robot).
# All angles in degrees, velocities deg/s, accelerations deg/s^2 (embody.robot converts to radians).
# Servo convention: servo_angle = direction * joint_angle + zero_offset (0 = servo centre, tick 2048).
# The project's MJCF uses Menagerie's joint names, axes and signs, which equal ROBOTIS' own, so
# direction is +1 everywhere and zero offsets come from calibration (ROBOTIS' offset.yaml is all 0).
#
# Joint limits: the envelope the stock ROBOTIS motion file (op3_action_module motion_4095.bin) uses,
# widened by 10 deg, clipped to +-170 deg (away from the position-mode seam at +-180); head_pan +-90
# (the pan servo is unobstructed; the motion file only uses +-48). The MJCF's ranges (the mechanical
# envelope) lie a further 10 deg outside these.
# max_velocity 206 deg/s = 3.6 rad/s: 75 % of the XM430-W350's 46 rpm (4.82 rad/s) no-load speed at
# 12 V, because the OP3 runs from an 11.1 V pack and speed falls with load.
# max_acceleration 2300 deg/s^2 = 40 rad/s^2: about half of stall torque (4.1 N m) over the reflected
# rotor inertia plus an arm (0.045 + ~0.002 kg m^2).
name: op3
description: ROBOTIS OP3 (20 DOF, XM430-W350, Protocol 2.0)
mjcf: op3/op3.xml            # Menagerie's own model instead: menagerie:robotis_op3/op3.xml (MENAGERIE_ROOT)
base: floating               # legs are held at standing_pose; gestures drive arms and head
rate_hz: 30
bus: {port: /dev/ttyUSB0, baudrate: 2000000, protocol: 2.0}

joint_defaults: {model: XM430-W350, direction: 1, zero_offset: 0, max_velocity: 206, max_acceleration: 2300}

joints:                      # stream/bus order
  - {name: r_sho_pitch,  id:  1, limits: [-147,  170], rest: 0}
  - {name: l_sho_pitch,  id:  2, limits: [-165,  147], rest: 0}
  - {name: r_sho_roll,   id:  3, limits: [ -96,  114], rest: -75}
  - {name: l_sho_roll,   id:  4, limits: [-115,   96], rest: 75}
  - {name: r_el,         id:  5, limits: [ -12,  158], rest: 0}
  - {name: l_el,         id:  6, limits: [-158,   15], rest: 0}
  - {name: r_hip_yaw,    id:  7, limits: [ -23,   23], rest: 0}
  - {name: l_hip_yaw,    id:  8, limits: [ -23,   23], rest: 0}
  - {name: r_hip_roll,   id:  9, limits: [ -10,   36], rest: 0}
  - {name: l_hip_roll,   id: 10, limits: [ -36,   10], rest: 0}
  - {name: r_hip_pitch,  id: 11, limits: [ -38,  122], rest: 20}
  - {name: l_hip_pitch,  id: 12, limits: [-122,   38], rest: -20}
  - {name: r_knee,       id: 13, limits: [-152,   10], rest: -40}
  - {name: l_knee,       id: 14, limits: [ -10,  153], rest: 40}
  - {name: r_ank_pitch,  id: 15, limits: [-114,   39], rest: -20}
  - {name: l_ank_pitch,  id: 16, limits: [ -38,  114], rest: 20}
  - {name: r_ank_roll,   id: 17, limits: [ -23,   79], rest: 0}
  - {name: l_ank_roll,   id: 18, limits: [ -79,   23], rest: 0}
  - {name: head_pan,     id: 19, limits: [ -90,   90], rest: 0}
  - {name: head_tilt,    id: 20, limits: [-127,   29], rest: 0}

# Joints gestures do not drive, held here whatever a trajectory says (a slight crouch: hip, knee and
# ankle pitch in a 1:2:1 ratio keep the soles flat).
standing_pose:
  r_hip_yaw: 0
  l_hip_yaw: 0
  r_hip_roll: 0
  l_hip_roll: 0
  r_hip_pitch: 20
  l_hip_pitch: -20
  r_knee: -40
  l_knee: 40
  r_ank_pitch: -20
  l_ank_pitch: 20
  r_ank_roll: 0
  l_ank_roll: 0

# Thresholds for `embody validate` (owner: robot/simulation).
validation:
  settle_s: 0.5                      # hold the first frame this long before replaying (floating base lands)
  achieved_limit_tolerance_deg: 2.0  # achieved positions may overshoot a limit by this much
  velocity_factor: 1.0               # commanded velocity must stay <= factor * max_velocity
  acceleration_factor: 1.0           # commanded acceleration must stay <= factor * max_acceleration
  penetration_tolerance_mm: 1.0      # self-contact deeper than this between non-adjacent bodies fails
  tracking_max_deg: 15.0             # worst |achieved - commanded| per joint
  tracking_rms_deg: 5.0
  saturation_share_max: 0.05         # share of steps with any actuator at its force limit ...
  saturation_sustained_s: 0.1        # ... for at least this long (a momentary peak is the loop working)
  # The streamer sets Feedforward 1st Gain (register 90) and a one-frame time-based profile, so the
  # XM430's PWM gets the desired velocity times the back-EMF constant on top of P: the loop no longer
  # trails a moving target by b/kp * v (40 ms x v; 8 deg at 3.6 rad/s). 1.0 = fully cancelled, 0 = pure
  # P; 0.8 (the rest, 8 ms, is allowed for by tracking) overshoots less when braking and leaves PWM
  # headroom for a sagging battery. See docs/robots.md section 5.
  velocity_feedforward: 0.8
  tilt_max_deg: 15.0                 # torso tilt from vertical (floating base)
  foot_slide_max_mm: 15.0            # horizontal drift of either foot
  feet_contact_min_share: 0.95       # share of frames with both feet on the floor
  soft_checks: [saturation]          # reported, but do not fail the run

# Thresholds for the 30 Hz streamer's monitoring (owner: streaming; defaults from the XM430 e-manual).
monitoring:
  tracking_error_deg: 20.0           # |present - goal| beyond this on any joint -> warning, then abort
  tracking_error_ticks_abort: 3      # consecutive ticks over the threshold before a safe abort
  temperature_warn_c: 65
  temperature_abort_c: 75            # servo Temperature Limit default is 80 C
  voltage_min_v: 10.0                # XM430 Min Voltage Limit 9.5 V; OP3 3S pack
  voltage_max_v: 16.0

# Human -> robot mapping (owner: retargeting; interpreted by retarget/, passed through raw here).
retarget:
  skeleton: twh                # human skeleton mapping (configs/skeletons/twh.yaml); --skeleton overrides
  # The robot's body frame: body_link (forward +x, up +z). The OP3 has no waist, so the human frame is the
  # chest's heading only: a lean of the human's upper body reaches neither the arms nor the head.
  frame: {body: body_link, forward: "+x", up: "+z", human: "heading:chest"}
  joints: [head_pan, head_tilt, l_sho_pitch, l_sho_roll, l_el, r_sho_pitch, r_sho_roll, r_el]
  # Elbows bend one way only, like a human's: the servo range past straight would be a second branch.
  bounds: {l_el: [-158, 0], r_el: [0, 158]}
  points:                      # robot keypoints (MJCF body + offset in metres, as in BODY_25 keypoint models)
    l_shoulder: {body: l_sho_pitch_link}
    l_elbow: {body: l_el_link, pos: [-0.019, 0.0, 0.0]}
    l_wrist: {body: l_el_link, pos: [-0.019, 0.145, 0.0]}
    r_shoulder: {body: r_sho_pitch_link}
    r_elbow: {body: r_el_link, pos: [-0.019, 0.0, 0.0]}
    r_wrist: {body: r_el_link, pos: [-0.019, -0.145, 0.0]}
  # 3 joints per arm cannot match hand and elbow at once: the hand (direction + reach as a fraction of
  # arm length) wins, the upper-arm direction takes what is left (see docs/retarget.md for the trade-off).
  # Upper arm 1.5 (was 1): with the geoms' collision the plan's upper arm came to 43.4 degrees (mean of the
  # GENEA clips); 1.5 gives 43.1 for 0.1 degree of hand direction, 2 gives 42.8 for 0.2 (docs/retarget.md).
  terms:
    l_hand: {kind: reach, from: l_shoulder, to: l_wrist, via: [l_elbow], weight: 300.0}
    r_hand: {kind: reach, from: r_shoulder, to: r_wrist, via: [r_elbow], weight: 300.0}
    l_upper_arm: {kind: direction, from: l_shoulder, to: l_elbow, weight: 1.5}
    r_upper_arm: {kind: direction, from: r_shoulder, to: r_elbow, weight: 1.5}
    head: {kind: orientation, human: head, robot: head_tilt_link, weight: 0.5}
  # Self-collision from the MJCF's own collision geoms (retarget/collision.py): every pair the solved
  # joints move relative to each other keeps `margin` (m) of clearance, a hard constraint of the
  # whole-trajectory plan and a penalty of `weight` per square metre in the per-frame IK (1e5: 1 cm inside
  # the margin costs as much as 0.1 arm length of hand error). Validation collides the same geoms, on
  # the commanded path and on the simulated servos' achieved one: at 5 mm the causal path (online without
  # look-ahead) let the lagging right forearm touch the right hip by 1.5 mm on twh_sample1 (frame 194), so
  # that pair keeps 8 mm (8 mm for every pair cost the plan 0.4 deg of hand direction; the same 8 mm on
  # the left pair too moved a random wild motion's plan by 9 deg and is not needed on any GENEA clip).
  collision:
    margin: 0.005
    pairs: [{bodies: [r_el_link, r_hip_pitch_link], margin: 0.008}]
    weight: 100000.0
  posture_weight: 0.01         # pulls joints no term observes (none here) towards rest
  continuity_weight: 0.1       # pulls each frame towards the previous one: no jumps between IK branches
  iterations: 2                # LM steps per frame, warm-started (1-3 give the same figures after the limits)
  # How the robot plays a motion. As written (neutral) for human mocap: the GENEA figures in
  # docs/retarget.md are measured with these and every GENEA sample passes validation with them.
  smoothing_hz: null           # optional low-pass before the limits (--smooth HZ)
  amplitude: 1.0               # share of the motion's rotations from the rest pose played (--amplitude)
  joint_margin_deg: 0          # solved joints stay this far inside their servo limits (validation: real ones)
  # Model-generated motion (`embody perform`, `embody demo`; `embody retarget --profile generated`),
  # measured on the demo model's output (docs/demo.md): its strokes are full human size and hug the
  # limits, where the physics-driven servos overshoot by ~4 deg (validation allows 2), and its forearms
  # passed within 1-3 mm of the torso with the keep-out boxes that preceded the geoms. Without this
  # profile every tried seed of the demo speech failed validation; with it seeds 0, 1 and 2 pass.
  profiles:
    generated:
      amplitude: 0.75          # a quarter smaller: the OP3's short arms stay off their limits
      smoothing_hz: 4.0        # the demo model's residual fast motion (~2 kinematic beats/s; corpus 0.9)
      joint_margin_deg: 6      # commanded >= 6 deg inside each limit: a 4 deg overshoot stays inside
      collision: {margin: 0.02} # 2 cm between the geoms (was 4 cm from the capsule axes to the torso box)
