# VRM humanoid bones <- the GENEA 2023 / Talking With Hands skeleton (root `body_world`, `b_*` joints).
# Read by embody.avatar.vrm (owner: avatar). The TWH rest pose is a T-pose (Y up, facing +Z, left arm
# along +X), so no `tpose:` corrections are needed.
#
# Each VRM bone lists the source joints it collapses, parent first; the last one's rotation carries the
# chain's twist (TWH's `*_arm_twist` / `*_wrist_twist` joints roll the upper arm / forearm) and `end`
# is the joint (or `end_site`) where the next VRM bone starts: the bone is turned so that it points from
# the chain's first joint to `end`, whatever the intermediate joints (scapula, twist, spine) did.
# align: direction (default with an `end`): the VRM bone points where the human bone points.
# align: rest: the VRM bone turns as the source chain turned from its T-pose. Used for the hips, the
#   torso, neck and head, shoulders, feet and thumbs, whose source T-pose directions are the mocap
#   skeleton's construction rather than a pose: TWH's spine zig-zags by 5-22 degrees and its neck
#   leans 27 degrees forward, and `b_*_arm` sits 4 cm below its scapula joint, which would slope an
#   avatar's shoulders by 18 degrees. A talker standing straight then leaves the avatar standing
#   straight, and every bone still turns exactly as the human's did.
name: twh
description: GENEA 2023 / Talking With Hands (TWH) mocap skeleton, 83 joints, centimetres
bones:
  hips:          {joints: [b_root], align: rest}
  spine:         {joints: [b_spine0, b_spine1], end: b_spine2, align: rest}
  chest:         {joints: [b_spine2], end: b_spine3, align: rest}
  upperChest:    {joints: [b_spine3], end: b_neck0, align: rest}
  neck:          {joints: [b_neck0], end: b_head, align: rest}
  head:          {joints: [b_head], end: b_head_null, align: rest}
  leftShoulder:      {joints: [b_l_shoulder, p_l_scap], end: b_l_arm, align: rest}
  leftUpperArm:      {joints: [b_l_arm, b_l_arm_twist], end: b_l_forearm}
  leftLowerArm:      {joints: [b_l_forearm, b_l_wrist_twist], end: b_l_wrist}
  leftHand:          {joints: [b_l_wrist], end: b_l_middle1}
  leftThumbProximal: {joints: [b_l_thumb0, b_l_thumb1], end: b_l_thumb2, align: rest}
  leftThumbIntermediate: {joints: [b_l_thumb2], end: b_l_thumb3, align: rest}
  leftThumbDistal:   {joints: [b_l_thumb3], end: end_site, align: rest}
  leftIndexProximal: {joints: [b_l_index1], end: b_l_index2}
  leftIndexIntermediate: {joints: [b_l_index2], end: b_l_index3}
  leftIndexDistal: {joints: [b_l_index3], end: end_site}
  leftMiddleProximal: {joints: [b_l_middle1], end: b_l_middle2}
  leftMiddleIntermediate: {joints: [b_l_middle2], end: b_l_middle3}
  leftMiddleDistal: {joints: [b_l_middle3], end: end_site}
  leftRingProximal: {joints: [b_l_ring1], end: b_l_ring2}
  leftRingIntermediate: {joints: [b_l_ring2], end: b_l_ring3}
  leftRingDistal: {joints: [b_l_ring3], end: end_site}
  leftLittleProximal: {joints: [b_l_pinky1], end: b_l_pinky2}
  leftLittleIntermediate: {joints: [b_l_pinky2], end: b_l_pinky3}
  leftLittleDistal: {joints: [b_l_pinky3], end: end_site}
  rightShoulder:      {joints: [b_r_shoulder, p_r_scap], end: b_r_arm, align: rest}
  rightUpperArm:      {joints: [b_r_arm, b_r_arm_twist], end: b_r_forearm}
  rightLowerArm:      {joints: [b_r_forearm, b_r_wrist_twist], end: b_r_wrist}
  rightHand:          {joints: [b_r_wrist], end: b_r_middle1}
  rightThumbProximal: {joints: [b_r_thumb0, b_r_thumb1], end: b_r_thumb2, align: rest}
  rightThumbIntermediate: {joints: [b_r_thumb2], end: b_r_thumb3, align: rest}
  rightThumbDistal:   {joints: [b_r_thumb3], end: end_site, align: rest}
  rightIndexProximal: {joints: [b_r_index1], end: b_r_index2}
  rightIndexIntermediate: {joints: [b_r_index2], end: b_r_index3}
  rightIndexDistal: {joints: [b_r_index3], end: end_site}
  rightMiddleProximal: {joints: [b_r_middle1], end: b_r_middle2}
  rightMiddleIntermediate: {joints: [b_r_middle2], end: b_r_middle3}
  rightMiddleDistal: {joints: [b_r_middle3], end: end_site}
  rightRingProximal: {joints: [b_r_ring1], end: b_r_ring2}
  rightRingIntermediate: {joints: [b_r_ring2], end: b_r_ring3}
  rightRingDistal: {joints: [b_r_ring3], end: end_site}
  rightLittleProximal: {joints: [b_r_pinky1], end: b_r_pinky2}
  rightLittleIntermediate: {joints: [b_r_pinky2], end: b_r_pinky3}
  rightLittleDistal: {joints: [b_r_pinky3], end: end_site}
  leftUpperLeg:      {joints: [b_l_upleg], end: b_l_leg}
  leftLowerLeg:      {joints: [b_l_leg], end: b_l_foot_twist}
  leftFoot:          {joints: [b_l_foot_twist, b_l_foot], end: end_site, align: rest}
  rightUpperLeg:      {joints: [b_r_upleg], end: b_r_leg}
  rightLowerLeg:      {joints: [b_r_leg], end: b_r_foot_twist}
  rightFoot:          {joints: [b_r_foot_twist, b_r_foot], end: end_site, align: rest}
