# ZEGGS-style skeletons (root `Hips`, `Spine..Spine3`, `LeftArm/LeftForeArm/LeftHand`, centimetres, Y up).
# Their rest pose is not a T-pose (every bone points along +Y); only directions relative to the chest
# frame are compared, so the rest pose only has to tell up and left, which it does.
name: zeggs
up: "+y"
frame: chest
bones:
  pelvis: Hips
  spine: Spine1
  chest: Spine3
  neck: Neck
  head: Head
  l_shoulder: LeftArm
  l_elbow: LeftForeArm
  l_wrist: LeftHand
  r_shoulder: RightArm
  r_elbow: RightForeArm
  r_wrist: RightHand
