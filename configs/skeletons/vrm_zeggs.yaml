# VRM humanoid bones <- the ZEGGS (Ubisoft La Forge ZeroEGGS) BVH skeleton (root `Hips`, 75 joints).
# Read by embody.avatar.vrm (owner: avatar); the format is explained in vrm_twh.yaml.
#
# ZEGGS's rest pose (all channels zero) is NOT a T-pose: every bone of the arms points up (+Y) from the
# clavicles, the spine and legs are straight. `tpose:` gives the local rotations (Euler degrees, x y z
# about the parent's axes) that turn the rest pose into the T-pose the VRM rotations are measured
# from: the clavicles turned 90 degrees down to the sides, which leaves the arms along +-X with the
# palms down and the thumbs forward (the thumbs' rest offsets point +Z). Everything else already is.
name: zeggs
description: ZEGGS / ZeroEGGS gesture skeleton, 75 joints, centimetres, 60 fps
tpose:
  LeftShoulder: [0, 0, -90]
  RightShoulder: [0, 0, 90]
bones:
  hips:          {joints: [Hips], align: rest}
  spine:         {joints: [Spine], end: Spine1, align: rest}
  chest:         {joints: [Spine1, Spine2], end: Spine3, align: rest}
  upperChest:    {joints: [Spine3], end: Neck, align: rest}
  neck:          {joints: [Neck, Neck1], end: Head, align: rest}
  head:          {joints: [Head], end: HeadEnd, align: rest}
  leftShoulder:      {joints: [LeftShoulder], end: LeftArm, align: rest}
  leftUpperArm:      {joints: [LeftArm], end: LeftForeArm}
  leftLowerArm:      {joints: [LeftForeArm], end: LeftHand}
  leftHand:          {joints: [LeftHand], end: LeftHandMiddle1}
  leftThumbProximal: {joints: [LeftHandThumb1], end: LeftHandThumb2, align: rest}
  leftThumbIntermediate: {joints: [LeftHandThumb2], end: LeftHandThumb3, align: rest}
  leftThumbDistal:   {joints: [LeftHandThumb3], end: LeftHandThumb4, align: rest}
  leftIndexProximal: {joints: [LeftHandIndex1], end: LeftHandIndex2}
  leftIndexIntermediate: {joints: [LeftHandIndex2], end: LeftHandIndex3}
  leftIndexDistal: {joints: [LeftHandIndex3], end: LeftHandIndex4}
  leftMiddleProximal: {joints: [LeftHandMiddle1], end: LeftHandMiddle2}
  leftMiddleIntermediate: {joints: [LeftHandMiddle2], end: LeftHandMiddle3}
  leftMiddleDistal: {joints: [LeftHandMiddle3], end: LeftHandMiddle4}
  leftRingProximal: {joints: [LeftHandRing1], end: LeftHandRing2}
  leftRingIntermediate: {joints: [LeftHandRing2], end: LeftHandRing3}
  leftRingDistal: {joints: [LeftHandRing3], end: LeftHandRing4}
  leftLittleProximal: {joints: [LeftHandPinky1], end: LeftHandPinky2}
  leftLittleIntermediate: {joints: [LeftHandPinky2], end: LeftHandPinky3}
  leftLittleDistal: {joints: [LeftHandPinky3], end: LeftHandPinky4}
  rightShoulder:      {joints: [RightShoulder], end: RightArm, align: rest}
  rightUpperArm:      {joints: [RightArm], end: RightForeArm}
  rightLowerArm:      {joints: [RightForeArm], end: RightHand}
  rightHand:          {joints: [RightHand], end: RightHandMiddle1}
  rightThumbProximal: {joints: [RightHandThumb1], end: RightHandThumb2, align: rest}
  rightThumbIntermediate: {joints: [RightHandThumb2], end: RightHandThumb3, align: rest}
  rightThumbDistal:   {joints: [RightHandThumb3], end: RightHandThumb4, align: rest}
  rightIndexProximal: {joints: [RightHandIndex1], end: RightHandIndex2}
  rightIndexIntermediate: {joints: [RightHandIndex2], end: RightHandIndex3}
  rightIndexDistal: {joints: [RightHandIndex3], end: RightHandIndex4}
  rightMiddleProximal: {joints: [RightHandMiddle1], end: RightHandMiddle2}
  rightMiddleIntermediate: {joints: [RightHandMiddle2], end: RightHandMiddle3}
  rightMiddleDistal: {joints: [RightHandMiddle3], end: RightHandMiddle4}
  rightRingProximal: {joints: [RightHandRing1], end: RightHandRing2}
  rightRingIntermediate: {joints: [RightHandRing2], end: RightHandRing3}
  rightRingDistal: {joints: [RightHandRing3], end: RightHandRing4}
  rightLittleProximal: {joints: [RightHandPinky1], end: RightHandPinky2}
  rightLittleIntermediate: {joints: [RightHandPinky2], end: RightHandPinky3}
  rightLittleDistal: {joints: [RightHandPinky3], end: RightHandPinky4}
  leftUpperLeg:      {joints: [LeftUpLeg], end: LeftLeg}
  leftLowerLeg:      {joints: [LeftLeg], end: LeftFoot}
  leftFoot:          {joints: [LeftFoot], end: LeftToeBase, align: rest}
  leftToes:          {joints: [LeftToeBase], end: LeftToeBaseEnd, align: rest}
  rightUpperLeg:      {joints: [RightUpLeg], end: RightLeg}
  rightLowerLeg:      {joints: [RightLeg], end: RightFoot}
  rightFoot:          {joints: [RightFoot], end: RightToeBase, align: rest}
  rightToes:          {joints: [RightToeBase], end: RightToeBaseEnd, align: rest}
