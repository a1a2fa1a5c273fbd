# Poppy Torso: 13 Dynamixel servos (MX-28, AX-12A head) on one Protocol 1.0 bus at 1 Mbps, fixed base.
# All angles in degrees, velocities deg/s, accelerations deg/s^2 (embody.robot converts to radians).
# Servo convention: servo_angle = direction * joint_angle + zero_offset (0 = servo centre).
# From poppy-project/poppy-torso's pypot configuration (poppy_torso.json): ids, type, orientation
# ("indirect" -> direction -1), offset (zero_offset = direction * offset, which is exactly pypot's
# register mapping raw = orientation * (angle + offset)), angle_limit -> limits. The joint angle is
# pypot's angle, which the URDF's limits use too (they agree with angle_limit on 11 of 13 joints).
# max_velocity: 75 % of no-load speed at 12 V (MX-28 55 rpm = 5.8 rad/s -> 247 deg/s;
# AX-12A 59 rpm = 6.2 rad/s -> 265 deg/s); max_acceleration 1700 deg/s^2 (~30 rad/s^2).
# Limits cut at the position-mode seam: with their +-90 deg offsets five joints' angle_limits map past
# tick 0 or 4095 (MX-28: 0..4095 over 360 deg), which the servo cannot reach (pypot's l_elbow_y -140
# would be servo angle -230 deg). Cut to 3 deg inside the seam (89.9 deg of joint angle): the 2 deg
# overshoot `embody validate` accepts (achieved_limit_tolerance_deg) plus 1 deg, so an accepted
# overshoot never wraps the encoder. The arms' rest moves with it (87 instead of 90 deg, arms hanging).
# tests/test_robot_poppy.py checks every shipped robot against its servos' reachable ticks.
name: poppy_torso
description: Poppy Torso (13 DOF, MX-28 + AX-12A, Protocol 1.0)
mjcf: poppy_torso/poppy_torso.xml
base: fixed
rate_hz: 30
bus: {port: /dev/ttyACM0, baudrate: 1000000, protocol: 1.0}

joint_defaults: {model: MX-28, direction: 1, zero_offset: 0, max_velocity: 247, max_acceleration: 1700}

# pypot angle_limit before the seam cut: l_shoulder_y -120..155, l_shoulder_x -105..110, l_elbow_y
# -140..0, r_shoulder_y -155..120, r_shoulder_x -110..105.
joints:                      # stream/bus order
  - {name: abs_z,        id: 33, limits: [ -80,   80]}
  - {name: bust_y,       id: 34, direction: -1, limits: [ -46,   23]}
  - {name: bust_x,       id: 35, direction: -1, limits: [ -40,   40]}
  - {name: head_z,       id: 36, model: AX-12A, limits: [-100,  100], max_velocity: 265}
  - {name: head_y,       id: 37, model: AX-12A, direction: -1, zero_offset: 25, limits: [0, 50], rest: 0,
     max_velocity: 265}
  - {name: l_shoulder_y, id: 41, zero_offset: 90, limits: [-120,   87], rest: 87}
  - {name: l_shoulder_x, id: 42, direction: -1, zero_offset: 90, limits: [ -87,  110], rest: 90}
  - {name: l_arm_z,      id: 43, direction: -1, limits: [ -90,   90]}
  - {name: l_elbow_y,    id: 44, zero_offset: -90, limits: [ -87,    0], rest: 0}
  - {name: r_shoulder_y, id: 51, direction: -1, zero_offset: -90, limits: [-155,   87], rest: -90}
  - {name: r_shoulder_x, id: 52, direction: -1, zero_offset: -90, limits: [-110,   87], rest: 87}
  - {name: r_arm_z,      id: 53, direction: -1, limits: [ -90,   90]}
  - {name: r_elbow_y,    id: 54, direction: -1, zero_offset: 90, limits: [   0,  147], rest: 0}

validation:
  settle_s: 0.2
  achieved_limit_tolerance_deg: 2.0
  velocity_factor: 1.0
  acceleration_factor: 1.0
  penetration_tolerance_mm: 1.0
  tracking_max_deg: 15.0
  tracking_rms_deg: 5.0
  saturation_share_max: 0.05
  soft_checks: [saturation]
  camera: {azimuth: 90, elevation: -10}  # the torso faces -y (its elbows flex towards -y)

monitoring:
  tracking_error_deg: 20.0
  tracking_error_ticks_abort: 3
  temperature_warn_c: 60
  temperature_abort_c: 70            # MX-28/AX-12A Temperature Limit default is 70-80 C
  voltage_min_v: 10.0
  voltage_max_v: 14.0

# Human -> robot mapping (owner: retargeting; interpreted by retarget/, passed through raw here).
retarget:
  skeleton: twh
  # Body frame: the chest link (its local +z faces forward, +y is up). Poppy can lean and twist (abs_z,
  # bust_y, bust_x), so arms and head are compared in the human's chest frame, and the torso term makes
  # the chest follow the human's chest relative to the pelvis heading.
  frame: {body: chest, forward: "+z", up: "+y", human: chest}
  # The bust carries the whole upper body on a soft MX-28 loop (kp 10 N m/rad): leaning to a limit with
  # the arms out, gravity alone pushes it up to 5.9 deg past the command (worst of 3000 random in-limit
  # poses: 1.02 N m / kp), more than validation's 2 deg. So the retargeter stops 4 deg short of the
  # servo limits on bust_y / bust_x (abs_z turns about the vertical and carries no gravity load).
  bounds: {bust_y: [-42, 19], bust_x: [-36, 36]}
  joints: [abs_z, bust_y, bust_x, head_z, head_y, l_shoulder_y, l_shoulder_x, l_arm_z, l_elbow_y,
           r_shoulder_y, r_shoulder_x, r_arm_z, r_elbow_y]
  points:
    l_shoulder: {body: l_shoulder_motor}                 # where the shoulder_x axis crosses shoulder_y
    l_elbow: {body: l_forearm}
    l_wrist: {body: l_forearm, pos: [0.0, 0.187, 0.0]}   # end of the forearm (the hand is part of it)
    r_shoulder: {body: r_shoulder_motor}
    r_elbow: {body: r_forearm}
    r_wrist: {body: r_forearm, pos: [0.0, 0.187, 0.0]}
  # With an upper-arm twist joint (arm_z) hand and elbow can be matched together. Hand 100 : upper arm 10
  # (was 30 : 10 before the seam cut l_elbow_y to 87 deg of flexion and self-collision came in): the hand
  # gets back 3 deg on twh_sample2 for 4.5 deg of upper-arm direction (docs/retarget.md).
  terms:
    l_hand: {kind: reach, from: l_shoulder, to: l_wrist, via: [l_elbow], weight: 100.0}
    r_hand: {kind: reach, from: r_shoulder, to: r_wrist, via: [r_elbow], weight: 100.0}
    l_upper_arm: {kind: direction, from: l_shoulder, to: l_elbow, weight: 10.0}
    r_upper_arm: {kind: direction, from: r_shoulder, to: r_elbow, weight: 10.0}
    head: {kind: orientation, human: head, robot: head, weight: 0.5}
    torso: {kind: orientation, human: chest, robot: chest, weight: 1.0,
            frame: {human: "heading:pelvis", robot: base}}
  # Self-collision from the MJCF's own collision geoms (retarget/collision.py): every pair the solved
  # joints move relative to each other (arms against chest, bust motors, neck, head and each other) keeps
  # `margin` (m), a hard constraint of the plan and a penalty of `weight` per square metre in the IK.
  collision:
    margin: 0.005
    weight: 100000.0
  posture_weight: 0.01
  continuity_weight: 0.1
  iterations: 2
  smoothing_hz: null
  amplitude: 1.0               # playback settings, neutral; no `generated` profile: none was measured on
  joint_margin_deg: 1          # Poppy (`embody perform` plays the section as written). 1 deg: the
  # whole-trajectory plan brakes at full deceleration right up to a limit, and the MX-28 loops overshoot
  # by up to 1.07 deg there (twh_sample1, l_shoulder_y, frame 275; 0 with the causal limiter's later stroke)
