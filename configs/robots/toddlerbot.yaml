# ToddlerBot (vulcan-forge/toddlerbot @f4daa9f, MIT, Copyright (c) 2023 Haochen Shi): 30 Dynamixel servos
# (XC330, XC430, 2XC430, 2XL430, XM430) on one Protocol 2.0 bus at 2 Mbps, ids 0..29 as upstream's
# config.json. All angles in degrees, velocities deg/s, accelerations deg/s^2.
# Servo convention: servo_angle = direction * joint_angle + zero_offset (0 = servo centre, tick 2048).
#
# Joints are the project MJCF's degrees of freedom (configs/robots/toddlerbot/toddlerbot.xml: one hinge per
# servo, the joint the link turns about; its header says what is upstream's). Limits are upstream's joint
# ranges (config.json lower/upper of the driven joint), except the shoulder pitch, cut 3 deg inside the
# position-mode seam at +-180 (as Poppy's are). rest is upstream's standing pose (config.json default_pos
# through each transmission: arms a little out, elbows bent).
#
# WHAT TODAY'S SCHEMA CANNOT SAY YET (engineer B adds it; the upstream facts are in docs/robots.md,
# "ToddlerBot"): the real servo models (today's loader knows only AX-12A, MX-28, MX-64, XL430-W250 and
# XM430-W350: substitutes below, the real model in each line's comment), gear ratios (direction is +-1:
# the neck yaw's 10/11 gear is written as -1, so a real neck would turn 10 % short; hip yaw 6/7 is held
# at 0 and exact), the waist's bevel differential (waist_roll and waist_yaw are driven by servos 2 and 3
# together: written here as if servo 2 drove the roll and 3 the yaw, which is right in simulation and on
# the emulator and WRONG on a real waist), per-joint gains (upstream writes P 350..2700, the MJCF's kp
# are those gains) and extended-position mode with upstream's offsets (zero_offset 0 here: calibrate with
# `embody calibrate`; upstream's own robot's offsets are in docs/robots.md).
#
# max_velocity: 75 % of the real model's no-load speed at its rated voltage (e-manual: XC330-T288 65 rpm,
# XC430-W150 106 rpm, 2XC430-W250 64 rpm, 2XL430-W250 57 rpm, XM430-W210 77 rpm), times the gear's
# joint/servo ratio (neck yaw 10/11, hip yaw 6/7). The waist's two servos share both joints
# (servo rates = 12/7 roll +- 12/5 yaw): 70 deg/s each keeps both servos under 75 % together.
name: toddlerbot
description: ToddlerBot (30 DOF, XC330/XC430/2XC430/2XL430/XM430, Protocol 2.0)
mjcf: toddlerbot/toddlerbot.xml
base: floating               # legs are held at standing_pose; gestures drive arms, neck and waist
rate_hz: 30
bus: {port: /dev/ttyUSB0, baudrate: 2000000, protocol: 2.0}

joint_defaults: {model: XL430-W250, direction: 1, zero_offset: 0, max_velocity: 255, max_acceleration: 1700}

joints:                      # stream/bus order = upstream ids
  - {name: neck_yaw,          id:  0, direction: -1, limits: [-150, 150], max_velocity: 260}   # XC330-T288, gear 10/11
  - {name: neck_pitch,        id:  1, limits: [ -80,  35], max_velocity: 290}                 # XC330-T288, 4-bar 1:1
  - {name: waist_roll,        id:  2, limits: [ -30,  30], max_velocity: 70}                  # XC330-T288 (waist_act_1)
  - {name: waist_yaw,         id:  3, limits: [ -90,  90], max_velocity: 70}                  # XC330-T288 (waist_act_2)
  - {name: left_hip_pitch,    id:  4, limits: [ -90, 135], max_velocity: 285}                 # 2XC430-W250
  - {name: left_hip_roll,     id:  5, limits: [ -45,  45], max_velocity: 285}                 # 2XC430-W250
  - {name: left_hip_yaw,      id:  6, direction: -1, limits: [ -90,  90], max_velocity: 250}  # XC330-T288, gear 6/7
  - {name: left_knee,         id:  7, model: XM430-W350, limits: [-120,   0], rest: -30.638,
     max_velocity: 345}                                                                       # XM430-W210, 4-bar 1:1
  - {name: left_ank_roll,     id:  8, limits: [ -90,  90], max_velocity: 475}                 # XC430-W150
  - {name: left_ank_pitch,    id:  9, model: XM430-W350, limits: [-100,  45], max_velocity: 345}  # XM430-W210
  - {name: right_hip_pitch,   id: 10, limits: [-135,  90], max_velocity: 285}                 # 2XC430-W250
  - {name: right_hip_roll,    id: 11, limits: [ -45,  45], max_velocity: 285}                 # 2XC430-W250
  - {name: right_hip_yaw,     id: 12, direction: -1, limits: [ -90,  90], max_velocity: 250}  # XC330-T288, gear 6/7
  - {name: right_knee,        id: 13, model: XM430-W350, limits: [   0, 120], rest: 30.638,
     max_velocity: 345}                                                                       # XM430-W210, 4-bar 1:1
  - {name: right_ank_roll,    id: 14, limits: [ -90,  90], max_velocity: 475}                 # XC430-W150
  - {name: right_ank_pitch,   id: 15, model: XM430-W350, limits: [ -45, 100], max_velocity: 345}  # XM430-W210
  - {name: left_sho_pitch,    id: 16, limits: [-177,  90], rest: 10, max_velocity: 475}       # XC430-W150
  - {name: left_sho_roll,     id: 17, limits: [ -90,  20], rest: -15}                         # 2XL430-W250
  - {name: left_sho_yaw,      id: 18, direction: -1, limits: [-150, 150], rest: -60}          # 2XL430-W250, gear 1:1
  - {name: left_elbow_roll,   id: 19, limits: [-110, 140], rest: 30}                          # 2XL430-W250
  - {name: left_elbow_yaw,    id: 20, direction: -1, limits: [-150, 150], rest: 60}           # 2XL430-W250, gear 1:1
  - {name: left_wrist_pitch,  id: 21, direction: -1, limits: [ -80, 110], rest: 0}            # 2XL430-W250, gear 1:1
  - {name: left_wrist_roll,   id: 22, limits: [-110,  80], rest: 0}                           # 2XL430-W250
  - {name: right_sho_pitch,   id: 23, limits: [ -90, 177], rest: -10, max_velocity: 475}      # XC430-W150
  - {name: right_sho_roll,    id: 24, limits: [ -90,  20], rest: -15}                         # 2XL430-W250
  - {name: right_sho_yaw,     id: 25, direction: -1, limits: [-150, 150], rest: 60}           # 2XL430-W250, gear 1:1
  - {name: right_elbow_roll,  id: 26, limits: [-110, 140], rest: 30}                          # 2XL430-W250
  - {name: right_elbow_yaw,   id: 27, direction: -1, limits: [-150, 150], rest: -60}          # 2XL430-W250, gear 1:1
  - {name: right_wrist_pitch, id: 28, direction: -1, limits: [-110,  80], rest: 0}            # 2XL430-W250, gear 1:1
  - {name: right_wrist_roll,  id: 29, limits: [ -80, 110], rest: 0}                           # 2XL430-W250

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
  # The torso (the free body; x forward, z up) is the frame: arms and head follow the human's chest, and
  # the waist turns the torso against the hips as the human's chest turns against the pelvis.
  frame: {body: torso, forward: "+x", up: "+z", human: "heading:chest"}
  joints: [neck_yaw, neck_pitch,
           left_sho_pitch, left_sho_roll, left_sho_yaw, left_elbow_roll, left_elbow_yaw,
           right_sho_pitch, right_sho_roll, right_sho_yaw, right_elbow_roll, right_elbow_yaw]
  # The waist carries the whole upper body over feet 12 cm long: kept to a quarter of its range.
  bounds: {left_elbow_roll: [0, 105], right_elbow_roll: [0, 105],
           left_sho_pitch: [-100, 30], right_sho_pitch: [-30, 100]}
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
    head: {kind: orientation, human: head, robot: head, weight: 0.5}
  # Self-collision: arm points stay outside a box around the torso's collision geom, by the 2XL430 case
  # spheres' radius (3.1 cm) plus 4 mm.
  keep_out:
    bodies: [torso, waist_link, left_hip_yaw_link, right_hip_yaw_link, left_ank_pitch_link, right_ank_pitch_link]
    points: [l_shoulder_case, l_upper_arm, l_elbow, l_forearm, l_wrist, l_palm, l_hand,
             r_shoulder_case, r_upper_arm, r_elbow, r_forearm, r_wrist, r_palm, r_hand]
    margin: 0.045
    weight: 100000.0
  apart:
    pairs: [[l_wrist, r_wrist], [l_palm, r_palm], [l_hand, r_hand], [l_forearm, r_forearm],
            [l_palm, head], [r_palm, head], [l_hand, head], [r_hand, head], [l_wrist, head], [r_wrist, head]]
    distance: 0.09
    weight: 3000.0
  posture_weight: 0.01
  continuity_weight: 0.1
  iterations: 2
  smoothing_hz: null
  amplitude: 1.0
  joint_margin_deg: 0
