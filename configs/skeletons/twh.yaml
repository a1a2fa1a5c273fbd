# GENEA 2023 / Talking With Hands skeleton (root `body_world`, `b_*` bones, centimetres, Y up).
# Semantic names on the left are the vocabulary the robots' `retarget:` sections use; values are the
# BVH joint names whose positions (and, for frames and orientation terms, global rotations) are read.
name: twh
up: "+y"            # world up of the rest pose (BVH convention of this skeleton)
frame: chest        # arms and head are compared in this bone's frame, so root turns and walking do not leak
bones:
  pelvis: b_root
  spine: b_spine1
  chest: b_spine3
  neck: b_neck0
  head: b_head
  l_shoulder: b_l_arm
  l_elbow: b_l_forearm
  l_wrist: b_l_wrist
  r_shoulder: b_r_arm
  r_elbow: b_r_forearm
  r_wrist: b_r_wrist
