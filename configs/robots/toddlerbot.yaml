# ToddlerBot (vulcan-forge/toddlerbot @f4daa9f, MIT, Copyright (c) 2023 Haochen Shi): 30 Dynamixel servos
# (XC330, XC430, 2XC430, 2XL430, XM430) on one Protocol 2.0 bus at 2 Mbps, ids 0..29 as upstream's
# config.json. All angles in degrees, velocities deg/s, accelerations deg/s^2.
# Servo convention (embody.transmission): servo_angle = gear_ratio * joint_angle + zero_offset (0 = the
# servo's centre tick 2048); gear_ratio is servo turns per joint turn, its sign the direction. The facts
# below are upstream's (config.json, toddlerbot.xml; collected in docs/robots.md "ToddlerBot"):
# - models: upstream names only the family; the 12 V variants (upstream refuses to start below 10 V):
#   XC330-T288, XC430-W150, 2XC430-W250 (hips, two ids per case), 2XL430-W250 (arms), XM430-W210.
# - gears: neck yaw 10/11 and hip yaw 6/7 reversed (joint = -r * servo upstream, so gear_ratio = -1/r:
#   -1.1 and -7/6); shoulder yaw, elbow yaw and wrist pitch 1:1 reversed (-1); the four-bar neck pitch and
#   knees 1:1.
# - the waist is a bevel differential: waist_roll = 7/24 (-a1 + a2), waist_yaw = 5/24 (a1 + a2) for the
#   servos a1 (id 2) and a2 (id 3): `couplings` below (upstream's tendon coefficients, inverted exactly).
# - gains: upstream's Position P/I/D registers per servo (P 350..2700); the MJCF's kp are P / 128 (upstream's
#   identified model) reflected through each transmission, and `embody validate` checks them against these.
# - extended-position (multi-turn) mode on every servo, as upstream runs them: the waist servos turn
#   +-268 deg, and upstream's own zero offsets (docs/robots.md) put most ranges across the +-180 deg seam.
#   zero_offset is 0 here: record this robot's with `embody calibrate` (its servos' offsets differ from
#   upstream's robot's); max_calibration_offset 180 allows any mounting within one turn.
name: toddlerbot
description: ToddlerBot (30 DOF, XC330/XC430/2XC430/2XL430/XM430, Protocol 2.0)
mjcf: toddlerbot/toddlerbot.xml
base: floating               # legs are held at standing_pose; gestures drive arms, neck and waist
rate_hz: 30
bus: {port: /dev/ttyUSB0, baudrate: 2000000, protocol: 2.0}

joint_defaults: {model: 2XL430-W250, gear_ratio: 1, zero_offset: 0, max_velocity: 255, max_acceleration: 1700,
                 mode: extended_position, max_calibration_offset: 180, gains: {p: 700, i: 0, d: 0}}

joints:                      # stream/bus order = upstream ids
  - {name: neck_yaw, id: 0, model: XC330-T288, gear_ratio: -1.1, limits: [-150, 150], max_velocity: 260, gains: {p: 1500, i: 0, d: 0}}
  - {name: neck_pitch, id: 1, model: XC330-T288, limits: [ -80,  35], max_velocity: 290, gains: {p: 1500, i: 0, d: 0}}
  - {name: waist_roll, id: 2, model: XC330-T288, limits: [ -30,  30], max_velocity: 70, gains: {p: 1500, i: 0, d: 0}}
  - {name: waist_yaw, id: 3, model: XC330-T288, limits: [ -90,  90], max_velocity: 70, gains: {p: 1500, i: 0, d: 0}}
  - {name: left_hip_pitch, id: 4, model: 2XC430-W250, limits: [ -90, 135], max_velocity: 285, gains: {p: 2100, i: 0, d: 0}}
  - {name: left_hip_roll, id: 5, model: 2XC430-W250, limits: [ -45,  45], max_velocity: 285, gains: {p: 2100, i: 0, d: 0}}
  - {name: left_hip_yaw, id: 6, model: XC330-T288, gear_ratio: -1.1666667, limits: [ -90,  90], max_velocity: 250, gains: {p: 1500, i: 0, d: 0}}
  - {name: left_knee, id: 7, model: XM430-W210, limits: [-120,   0], rest: -30.638, max_velocity: 345, gains: {p: 2700, i: 0, d: 160}}
  - {name: left_ank_roll, id: 8, model: XC430-W150, limits: [ -90,  90], max_velocity: 475, gains: {p: 2100, i: 0, d: 0}}
  - {name: left_ank_pitch, id: 9, model: XM430-W210, limits: [-100,  45], max_velocity: 345, gains: {p: 2700, i: 0, d: 0}}
  - {name: right_hip_pitch, id: 10, model: 2XC430-W250, limits: [-135,  90], max_velocity: 285, gains: {p: 2100, i: 0, d: 0}}
  - {name: right_hip_roll, id: 11, model: 2XC430-W250, limits: [ -45,  45], max_velocity: 285, gains: {p: 2100, i: 0, d: 0}}
  - {name: right_hip_yaw, id: 12, model: XC330-T288, gear_ratio: -1.1666667, limits: [ -90,  90], max_velocity: 250, gains: {p: 1500, i: 0, d: 0}}
  - {name: right_knee, id: 13, model: XM430-W210, limits: [   0, 120], rest: 30.638, max_velocity: 345, gains: {p: 2700, i: 0, d: 160}}
  - {name: right_ank_roll, id: 14, model: XC430-W150, limits: [ -90,  90], max_velocity: 475, gains: {p: 2100, i: 0, d: 0}}
  - {name: right_ank_pitch, id: 15, model: XM430-W210, limits: [ -45, 100], max_velocity: 345, gains: {p: 2700, i: 0, d: 0}}
  - {name: left_sho_pitch, id: 16, model: XC430-W150, limits: [-177,  90], rest: 10, max_velocity: 475}
  - {name: left_sho_roll, id: 17, limits: [ -90,  20], rest: -15, gains: {p: 350, i: 0, d: 0}}
  - {name: left_sho_yaw, id: 18, gear_ratio: -1, limits: [-150, 150], rest: -60}
  - {name: left_elbow_roll, id: 19, limits: [-110, 140], rest: 30, gains: {p: 350, i: 0, d: 0}}
  - {name: left_elbow_yaw, id: 20, gear_ratio: -1, limits: [-150, 150], rest: 60}
  - {name: left_wrist_pitch, id: 21, gear_ratio: -1, limits: [ -80, 110], rest: 0}
  - {name: left_wrist_roll, id: 22, limits: [-110,  80], rest: 0}
  - {name: right_sho_pitch, id: 23, model: XC430-W150, limits: [ -90, 177], rest: -10, max_velocity: 475}
  - {name: right_sho_roll, id: 24, limits: [ -90,  20], rest: -15, gains: {p: 350, i: 0, d: 0}}
  - {name: right_sho_yaw, id: 25, gear_ratio: -1, limits: [-150, 150], rest: 60}
  - {name: right_elbow_roll, id: 26, limits: [-110, 140], rest: 30, gains: {p: 350, i: 0, d: 0}}
  - {name: right_elbow_yaw, id: 27, gear_ratio: -1, limits: [-150, 150], rest: -60}
  - {name: right_wrist_pitch, id: 28, gear_ratio: -1, limits: [-110,  80], rest: 0}
  - {name: right_wrist_roll, id: 29, limits: [ -80, 110], rest: 0}

# The waist's bevel differential (upstream toddlerbot.xml tendons waist_roll_coupling/waist_yaw_coupling,
# config.json offsets waist_roll_coef 7/24, waist_yaw_coef 5/24): joint angles from the two servo angles,
# rows (waist_roll, waist_yaw), columns the servos of those entries (id 2, id 3). The loader inverts it
# (servo angles = [[-12/7, 12/5], [12/7, 12/5]] x joint angles) and checks both servos' range and speed.
couplings:
  - joints: [waist_roll, waist_yaw]
    joint_from_servo: [[-0.29166667, 0.29166667], [0.20833333, 0.20833333]]

# Upstream's standing pose (toddlerbot.xml keyframe `home`, config.json default_pos): a crouch with the
# feet flat.
standing_pose:
  left_hip_pitch: 8.347
  left_hip_roll: 0
  left_hip_yaw: 0
  left_knee: -30.638
  left_ank_roll: 0
  left_ank_pitch: -21.741
  right_hip_pitch: -8.347
  right_hip_roll: 0
  right_hip_yaw: 0
  right_knee: 30.638
  right_ank_roll: 0
  right_ank_pitch: 21.741

# Thresholds for `embody validate`: the OP3's, except tracking. Upstream's arm gains are soft (Position P
# 350 on shoulder and elbow roll = kp 2.7 N m/rad in the MJCF): an arm held straight out sideways sags
# 15.7 deg under gravity alone (measured in this MJCF), so the OP3's 15 / 5 deg cannot hold at upstream's
# gains. 20 deg is the streamer's own tracking abort (monitoring.tracking_error_deg).
validation:
  settle_s: 0.5
  achieved_limit_tolerance_deg: 2.0
  velocity_factor: 1.0
  acceleration_factor: 1.0
  penetration_tolerance_mm: 1.0
  tracking_max_deg: 20.0
  tracking_rms_deg: 7.0
  saturation_share_max: 0.05
  saturation_sustained_s: 0.1
  velocity_feedforward: 0.8
  tilt_max_deg: 15.0
  foot_slide_max_mm: 15.0
  feet_contact_min_share: 0.95
  soft_checks: [saturation]
  # The MJCF's kp are the YAML's P gains / 128 (upstream's identified servo model, kp_sim = kp_real / 128)
  # reflected through each transmission; validation checks they agree, and scales them for --gains.
  kp_per_p_gain: 0.0078125

# Thresholds for the streamer's monitoring. Upstream refuses to start below 10 V; the XC330/XC430/2XL430
# take up to 12 V nominal (Max Voltage Limit 14.0 V), the XC330's Temperature Limit default is 70 C.
monitoring:
  tracking_error_deg: 20.0
  tracking_error_ticks_abort: 3
  temperature_warn_c: 60
  temperature_abort_c: 68
  voltage_min_v: 10.0
  voltage_max_v: 14.0

# Human -> robot mapping (interpreted by retarget/).
retarget:
  skeleton: twh
  # The torso (the free body; x forward, z up) is the frame, compared with the chest's heading only: the
  # robot cannot pitch at the waist, and with the full chest frame the head made up for every lean of the
  # human's chest and sat at its pitch limit (twh_sample1 head error 18.9 deg, 5.1 with the heading).
  frame: {body: torso, forward: "+x", up: "+z", human: "heading:chest"}
  # The waist (MJCF and YAML drive it) is held here. It was held for the hand-placed keep-out boxes of
  # before, which could not move with solved joints (with the waist solved the hands went 26-44 mm into
  # the hips); the MJCF's collision geoms now turn with every joint, but solving the waist has not been
  # re-tuned since. The wrists are held straight: no term sees them.
  joints: [neck_yaw, neck_pitch,
           left_sho_pitch, left_sho_roll, left_sho_yaw, left_elbow_roll, left_elbow_yaw,
           right_sho_pitch, right_sho_roll, right_sho_yaw, right_elbow_roll, right_elbow_yaw]
  # Beyond 105 deg of elbow flexion the hands reached the head (elbows bend one way, like a human's: the
  # rest of the range is a second branch). Shoulder pitch swings at most 30 deg back: not for balance any
  # more (`balance` below does that: with the full range twh_sample1 stands too, tilt 7.1 deg), but with
  # it the soft arm servos' tracking came within 0.2 deg of its 20 deg limit (left shoulder yaw, frame 196;
  # 14.6 with the bound, hands 4.85 against 4.8 deg). Forward (overhead) the range is the servos'.
  bounds: {left_elbow_roll: [0, 105], right_elbow_roll: [0, 105],
           left_sho_pitch: [-177, 30], right_sho_pitch: [-30, 177]}
  points:                      # where the arm's axes cross (MJCF body + offset in metres)
    l_shoulder: {body: left_sho_roll_link, pos: [0.0, 0.0, -0.019]}
    l_shoulder_case: {body: left_sho_roll_link, pos: [-0.0117, -0.0027, -0.0199]}   # 2XL430 sphere centre
    l_upper_arm: {body: left_sho_yaw_link, pos: [0.0, 0.0, 0.0168]}
    l_elbow: {body: left_elbow_roll_link, pos: [0.0, 0.0, -0.019]}
    l_forearm: {body: left_elbow_yaw_link, pos: [0.0, 0.0, 0.0133]}
    l_wrist: {body: left_wrist_pitch_link, pos: [0.0, 0.0, -0.0237]}
    l_hand: {site: left_ee_center}
    r_shoulder: {body: right_sho_roll_link, pos: [0.0, 0.0, -0.019]}
    r_shoulder_case: {body: right_sho_roll_link, pos: [-0.0117, -0.0027, -0.0199]}
    r_upper_arm: {body: right_sho_yaw_link, pos: [0.0, 0.0, 0.0168]}
    r_elbow: {body: right_elbow_roll_link, pos: [0.0, 0.0, -0.019]}
    r_forearm: {body: right_elbow_yaw_link, pos: [0.0, 0.0, 0.0133]}
    r_wrist: {body: right_wrist_pitch_link, pos: [0.0, 0.0, -0.0237]}
    r_hand: {site: right_ee_center}
    l_palm: {body: left_wrist_roll_link, pos: [0.0045, -0.02325, -0.019]}    # hand box centre
    r_palm: {body: right_wrist_roll_link, pos: [0.0045, -0.02325, -0.019]}
    head: {body: head, pos: [-0.0451, -0.0116, -0.0009]}                  # head box centre
  # Four joints to the wrist (shoulder pitch/roll/yaw, elbow): hand and elbow can both be matched, so the
  # upper arm's direction gets a real weight.
  terms:
    l_hand: {kind: reach, from: l_shoulder, to: l_wrist, via: [l_elbow], weight: 100.0}
    r_hand: {kind: reach, from: r_shoulder, to: r_wrist, via: [r_elbow], weight: 100.0}
    l_upper_arm: {kind: direction, from: l_shoulder, to: l_elbow, weight: 10.0}
    r_upper_arm: {kind: direction, from: r_shoulder, to: r_elbow, weight: 10.0}
    # The head at 2 (was 0.5): the neck is the cheapest mass for `balance` to move, and at 0.5 the plan spent
    # it (twh_sample1 head error 11.6 deg against 4.7 in the IK; 8.6 at 2, hands 4.7 against 4.8).
    head: {kind: orientation, human: head, robot: head, weight: 2.0}
  # Balance (retarget/balance.py, docs/retarget.md "ToddlerBot and balance"): the plan keeps the full arm
  # strokes, and at upstream's leg gains (kp = P / 128) the robot rocks on its legs under them: twh_sample1
  # tipped over its heels at frame ~295 (92 deg) with the centre of mass still 45 mm inside them. So the
  # centre of mass stays 4 cm inside the soles' polygon (12.0 x 11.6 cm, the standing one 5.6 cm from the
  # heels), and the plan is replayed in validation's simulator: where the torso tilts past 8 deg (the check
  # fails at 15), the second before gets 1 cm more margin and the clip is planned again from there
  # (twh_sample1: 2 replans).
  balance: {margin: 0.04, tilt_deg: 8, replans: 5, margin_step: 0.01, lookback_s: 1.0}
  posture_weight: 0.01
  continuity_weight: 0.1
  iterations: 2
  smoothing_hz: null
  amplitude: 1.0
  joint_margin_deg: 0
