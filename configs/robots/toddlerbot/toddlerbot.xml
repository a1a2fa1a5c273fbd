<!--
  ToddlerBot for embody, written for this project from the upstream ToddlerBot description
  (vulcan-forge/toddlerbot @f4daa9f: toddlerbot.xml, config.json, config_dynamics.json).
  Upstream licence (MIT): Copyright (c) 2023 Haochen Shi. Permission is hereby granted, free of charge, to any
  person obtaining a copy of this software and associated documentation files (the "Software"), to deal in the
  Software without restriction, including without limitation the rights to use, copy, modify, merge, publish,
  distribute, sublicense, and/or sell copies of the Software, and to permit persons to whom the Software is
  furnished to do so, subject to the following conditions: The above copyright notice and this permission
  notice shall be included in all copies or substantial portions of the Software. THE SOFTWARE IS PROVIDED
  "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF
  MERCHANTABILITY, FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE AUTHORS OR
  COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT
  OR OTHERWISE, ARISING FROM, OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE
  SOFTWARE.

  What is upstream's and what is this project's:
  * Kinematics: body frames, joint ranges and masses are upstream's, with one hinge per degree of freedom
    (30, one per servo). Upstream models each transmission as extra joints: a drive gear joint plus an
    equality constraint (neck yaw 10/11, hip yaw 6/7, shoulder yaw, elbow yaw and wrist pitch 1:1), four-bar
    linkages with rods and welds (neck pitch, knees: 1:1, measured on the upstream model) and a bevel
    differential driven by two servos through tendons (waist roll and yaw). Here those are collapsed onto the
    joint the link turns about (upstream's driven joint, named without _driven); the small gear, rod and
    bearing bodies are merged rigidly into their parent link (mass and inertia kept: 3.358 kg in all). The
    servo -> joint maps belong in configs/robots/toddlerbot.yaml (gear ratios, the waist coupling, servo ids).
    tests/test_toddlerbot.py checks every body frame against the upstream model (zero and random poses).
  * Joint dynamics: upstream's system-identified damping / armature / friction per servo family, reflected
    through the transmission onto the joint (x 1/ratio^2; the waist: x 2*(12/7)^2 for roll and 2*(12/5)^2 for
    yaw, the sum over its two servos), plus the driven joint's own values.
  * Actuators: upstream has <motor> (torque) actuators with its own PD law in Python; embody needs <position>
    actuators. kp is upstream's simulated gain kp_sim = Position P Gain register / 128 (N m/rad, 1500 -> 11.7
    for the XC330, 2100 -> 16.4 for the 2XC430 and XC430, 2700 -> 21.1 for the XM430, 700 -> 5.5 and
    350 -> 2.7 for the 2XL430 arm joints), reflected like the dynamics; forcerange is upstream's identified
    tau_max per family over the ratio (waist: both servos' sum). No torque-speed taper beyond the damping.
  * Collision: upstream's primitives (bounding boxes of its meshes for torso, waist/hips, thighs, shins and
    feet; spheres for the 2XL430 cases at shoulder, elbow and wrist; boxes for the hands). Added here, as
    estimates (no meshes in the upstream copy): the head, a box with the head's own mass and inertia (a
    uniform solid on the head frame's axes, 58 x 68 x 75 mm), and capsules (r 18 mm) for the upper-arm and
    forearm yaw links between the servo spheres. Upstream excludes every body pair except the feet and the
    floor; here only structural overlaps are excluded (below), so validation sees arms against torso, head,
    hips and each other.
  Angles in degrees.
-->
<mujoco model="toddlerbot">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.004" integrator="implicitfast" iterations="20" ls_iterations="10"/>
  <default>
    <joint axis="0 0 1"/>
    <geom contype="1" conaffinity="1" group="3" rgba="0.62 0.72 0.80 1" solref="0.008 1"/>
    <position inheritrange="1"/>
    <site group="5" type="sphere" size="0.005"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.33605">
      <freejoint name="root"/>
      <inertial pos="-0.00262148 -0.00333407 0.0655129" quat="0.497544 0.502457 -0.497737 -0.50224" mass="1.08665" diaginertia="0.00226653 0.00229974 0.00284507"/>
      <geom name="torso_col" type="box" pos="-0.0285 -5.0001e-05 0.070688" size="0.0705 0.0688 0.07275"/>
      <body name="neck_yaw_link" pos="0.016 0 0.122487" quat="1 0 0 0">
        <inertial pos="-0.00551371 -0.00271451 0.0203654" quat="-0.374726 0.334396 0.561297 0.657803" mass="0.0130558" diaginertia="8.137e-07 4.5673e-06 5.10284e-06"/>
        <joint name="neck_yaw" range="-150.00 150.00" damping="0.1621" armature="0.004235" frictionloss="0.0154"/>
        <body name="head" pos="0 0.004 0.0194" quat="-0.499092 -0.499092 -0.500906 0.500906">
          <inertial pos="-0.0450733 -0.0115774 -0.000874295" quat="0.202368 0.702527 -0.137759 -0.668226" mass="0.139895" diaginertia="8.8306e-05 0.000110153 0.000119943"/>
          <joint name="neck_pitch" range="-80.00 35.00" damping="0.134" armature="0.0035" frictionloss="0.014"/>
          <geom name="head_col" type="box" pos="-0.04507 -0.01158 -0.0008743" size="0.0291 0.0339 0.0376"/>
        </body>
      </body>
      <body name="waist_yaw_link" pos="0 0 0" quat="0 0 0 1">
        <inertial pos="-2.9089e-07 5.50356e-08 -0.012593" quat="0.707103 0.70711 2.47487e-05 -2.75772e-05" mass="0.0263372" diaginertia="1.5367e-06 6.98591e-06 7.30247e-06"/>
        <joint name="waist_yaw" range="-90.00 90.00" damping="1.652" armature="0.04562" frictionloss="0.0682"/>
        <body name="waist_link" pos="-0.0227079 0 -0.014" quat="-0.5 -0.5 0.5 0.5">
          <inertial pos="0 -0.0244903 -0.0242232" quat="0.688365 0.725365 -0.000101882 0.000101169" mass="0.109665" diaginertia="4.78555e-05 6.73954e-05 9.66105e-05"/>
          <joint name="waist_roll" range="-30.00 30.00" damping="1.276" armature="0.02237" frictionloss="0.078"/>
          <geom name="waist_col" type="box" pos="0 -0.02185 -0.02275" size="0.06 0.02875 0.035"/>
          <body name="left_hip_pitch_link" pos="0.056 -0.0401 -0.02275" quat="0.5 -0.5 -0.5 0.5">
            <inertial pos="-0.0120002 0.000495888 0.018504" quat="0.923867 0.382688 0.00167584 -0.00408566" mass="0.1106" diaginertia="2.28182e-05 3.02975e-05 3.14464e-05"/>
            <joint name="left_hip_pitch" range="-90.00 135.00" damping="0.075" armature="0.0044" frictionloss="0.252"/>
            <body name="left_hip_roll_link" pos="-0.024 0.019 0.019" quat="-0.5 0.5 0.5 0.5">
              <inertial pos="0 -0.0178994 -0.0190049" quat="-0.00024534 0.707107 -0.00024534 0.707107" mass="0.0154" diaginertia="3.21168e-06 5.14227e-06 6.26665e-06"/>
              <joint name="left_hip_roll" range="-45.00 45.00" damping="0.075" armature="0.0044" frictionloss="0.252"/>
              <body name="left_hip_yaw_link" pos="0 -0.033 -0.019" quat="-0.5 -0.5 -0.5 0.5">
                <inertial pos="-0.00941266 -0.0042137 0.0398237" quat="0.502175 0.36521 0.60499 -0.498428" mass="0.158784" diaginertia="4.59963e-05 8.7928e-05 9.87792e-05"/>
                <joint name="left_hip_yaw" range="-90.00 90.00" damping="0.1824" armature="0.004764" frictionloss="0.7013"/>
                <geom name="left_thigh_col" type="box" pos="-0.009275 -0.00435 0.052475" size="0.02927 0.0212 0.05248"/>
                <body name="left_knee_link" pos="0 -0.00875 0.08595" quat="0 0 0.707107 0.707107">
                  <inertial pos="-0.00421267 0.0395117 0.0092915" quat="0.507671 0.51563 0.506042 0.469379" mass="0.0319739" diaginertia="8.04755e-06 2.98525e-05 3.52428e-05"/>
                  <joint name="left_knee" range="-120.00 0.00" damping="0.08" armature="0.0012" frictionloss="0.134"/>
                  <body name="left_ank_pitch_link" pos="0 0.1 0.02775" quat="0 1 0 0">
                    <inertial pos="0.0177702 0.0123013 0.0188135" quat="0.99993 0.00142447 -0.00369817 0.0111912" mass="0.176764" diaginertia="4.72493e-05 0.000107094 0.000121859"/>
                    <joint name="left_ank_pitch" range="-100.00 45.00" damping="0.08" armature="0.0012" frictionloss="0.134"/>
                    <geom name="left_shin_col" type="box" pos="0.01935 0.012 0.0168" size="0.0424 0.02325 0.02332"/>
                    <body name="left_ank_roll_link" pos="0.02275 0 0.019" quat="0.5 -0.5 -0.5 0.5">
                      <inertial pos="-0.0270031 0 0.033764" quat="0.521295 0.521295 0.477757 -0.477757" mass="0.0426" diaginertia="9.88147e-06 3.74934e-05 3.75893e-05"/>
                      <joint name="left_ank_roll" range="-90.00 90.00" damping="0.127" armature="0.004" frictionloss="0.069"/>
                      <geom name="left_foot_col" type="box" pos="-0.0145 0 0.039" size="0.0245 0.021 0.06"/>
                      <site name="left_foot_center" pos="-0.039 0 0.039"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
          <body name="right_hip_pitch_link" pos="-0.056 -0.0401 -0.02275" quat="0.5 0.5 0.5 0.5">
            <inertial pos="-0.0120002 0.000495888 0.018504" quat="0.923867 0.382688 0.00167584 -0.00408566" mass="0.1106" diaginertia="2.28182e-05 3.02975e-05 3.14464e-05"/>
            <joint name="right_hip_pitch" range="-135.00 90.00" damping="0.075" armature="0.0044" frictionloss="0.252"/>
            <body name="right_hip_roll_link" pos="-0.024 0.019 0.019" quat="-0.5 0.5 0.5 0.5">
              <inertial pos="0 -0.0178994 -0.0190049" quat="-0.00024534 0.707107 -0.00024534 0.707107" mass="0.0154" diaginertia="3.21168e-06 5.14227e-06 6.26665e-06"/>
              <joint name="right_hip_roll" range="-45.00 45.00" damping="0.075" armature="0.0044" frictionloss="0.252"/>
              <body name="right_hip_yaw_link" pos="0 -0.033 -0.019" quat="-0.5 -0.5 -0.5 0.5">
                <inertial pos="0.00966683 -0.00421477 0.0395451" quat="0.495214 0.607991 0.36093 -0.504816" mass="0.155716" diaginertia="4.47951e-05 8.56752e-05 9.58502e-05"/>
                <joint name="right_hip_yaw" range="-90.00 90.00" damping="0.1824" armature="0.004764" frictionloss="0.7013"/>
                <geom name="right_thigh_col" type="box" pos="0.009275 -0.00435 0.052475" size="0.02927 0.0212 0.05248"/>
                <body name="right_knee_link" pos="0 -0.00875 0.08595" quat="0.707107 -0.707107 0 0">
                  <inertial pos="-0.00421267 -0.0395117 0.0092915" quat="0.51563 0.507671 -0.469379 -0.506042" mass="0.0319739" diaginertia="8.04755e-06 2.98525e-05 3.52428e-05"/>
                  <joint name="right_knee" range="0.00 120.00" damping="0.08" armature="0.0012" frictionloss="0.134"/>
                  <body name="right_ank_pitch_link" pos="0 -0.1 0.02775" quat="0 0 1 0">
                    <inertial pos="-0.0177702 0.0123013 0.0188145" quat="0.999928 0.00130926 0.00411536 -0.0111913" mass="0.176764" diaginertia="4.72484e-05 0.000107094 0.00012186"/>
                    <joint name="right_ank_pitch" range="-45.00 100.00" damping="0.08" armature="0.0012" frictionloss="0.134"/>
                    <geom name="right_shin_col" type="box" pos="-0.01935 0.012 0.0168" size="0.0424 0.02325 0.02332"/>
                    <body name="right_ank_roll_link" pos="-0.02275 0 0.019" quat="0.5 0.5 0.5 0.5">
                      <inertial pos="-0.0270031 0 0.033764" quat="0.521295 0.521295 0.477757 -0.477757" mass="0.0426" diaginertia="9.88147e-06 3.74934e-05 3.75893e-05"/>
                      <joint name="right_ank_roll" range="-90.00 90.00" damping="0.127" armature="0.004" frictionloss="0.069"/>
                      <geom name="right_foot_col" type="box" pos="-0.0145 0 0.039" size="0.0245 0.021 0.06"/>
                      <site name="right_foot_center" pos="-0.039 0 0.039"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="left_sho_pitch_link" pos="-0.0035 0.067 0.104237" quat="0.707107 -0.707107 0 0">
        <inertial pos="0 0 0.0129133" quat="0 0 0.707107 0.707107" mass="0.0086" diaginertia="1.83656e-06 3.51605e-06 4.01109e-06"/>
        <joint name="left_sho_pitch" range="-180.00 90.00" damping="0.127" armature="0.004" frictionloss="0.069"/>
        <body name="left_sho_roll_link" pos="-0.019 0 0.027" quat="0 -0.707107 0 0.707107">
          <inertial pos="-0.0119205 -0.0029885 -0.018563" quat="0.996978 0.0772508 -0.00231124 -0.00788787" mass="0.1212" diaginertia="2.90762e-05 3.34115e-05 3.79286e-05"/>
          <joint name="left_sho_roll" range="-90.00 20.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
          <geom name="left_shoulder_col" type="sphere" pos="-0.011709 -0.0026637 -0.01987" size="0.03117"/>
          <body name="left_sho_yaw_link" pos="0 -0.027 -0.019" quat="0.707107 0.707107 0 0">
            <inertial pos="0 0 0.0219761" quat="0.707107 0 0.707107 0" mass="0.0172" diaginertia="4.73924e-06 7.62509e-06 1.10453e-05"/>
            <joint name="left_sho_yaw" range="-150.00 150.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
            <geom name="left_upper_arm_col" type="capsule" fromto="0 0 0 0 0 0.045" size="0.018"/>
            <body name="left_elbow_roll_link" pos="0 0.019 0.0606" quat="0.707107 -0.707107 0 0">
              <inertial pos="-0.0119205 -0.0029885 -0.018563" quat="0.996978 0.0772508 -0.00231124 -0.00788787" mass="0.1212" diaginertia="2.90762e-05 3.34115e-05 3.79286e-05"/>
              <joint name="left_elbow_roll" range="-110.00 140.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
              <geom name="left_elbow_col" type="sphere" pos="-0.011709 -0.0026637 -0.01987" size="0.03117"/>
              <body name="left_elbow_yaw_link" pos="0 -0.027 -0.019" quat="-0.5 -0.5 -0.5 0.5">
                <inertial pos="4.05998e-08 0.00116401 0.0253225" quat="0.241587 0.664557 0.241587 0.664557" mass="0.0229" diaginertia="1.01997e-05 1.1604e-05 1.98383e-05"/>
                <joint name="left_elbow_yaw" range="-150.00 150.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                <geom name="left_forearm_col" type="capsule" fromto="0 0 0 0 0 0.03" size="0.018"/>
                <body name="left_wrist_pitch_link" pos="0 0.0237 0.0536" quat="0.707107 -0.707107 0 0">
                  <inertial pos="0.000420069 0.011752 -0.0248986" quat="0.437622 0.561571 -0.484642 -0.508179" mass="0.1261" diaginertia="3.19683e-05 3.47956e-05 4.11411e-05"/>
                  <joint name="left_wrist_pitch" range="-80.00 110.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                  <geom name="left_wrist_col" type="sphere" pos="-0.00085363 0.011719 -0.024337" size="0.03116"/>
                  <body name="left_wrist_roll_link" pos="0.019 0 -0.027" quat="0.707107 0 0.707107 0">
                    <inertial pos="0.00371326 -0.0421356 -0.0195131" quat="0.606107 0.363203 -0.605723 0.365811" mass="0.0395" diaginertia="1.34766e-05 2.43252e-05 2.583e-05"/>
                    <joint name="left_wrist_roll" range="-110.00 80.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                    <geom name="left_hand_col" type="box" pos="0.0045 -0.02325 -0.019" size="0.025 0.03375 0.037"/>
                    <site name="left_ee_center" pos="0.0045 -0.057 -0.019"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_sho_pitch_link" pos="-0.0035 -0.067 0.104237" quat="0 0 -0.707107 0.707107">
        <inertial pos="0 0 0.0129133" quat="0 0 0.707107 0.707107" mass="0.0086" diaginertia="1.83656e-06 3.51605e-06 4.01109e-06"/>
        <joint name="right_sho_pitch" range="-90.00 180.00" damping="0.127" armature="0.004" frictionloss="0.069"/>
        <body name="right_sho_roll_link" pos="-0.019 0 0.027" quat="0 -0.707107 0 0.707107">
          <inertial pos="-0.0119205 -0.0029885 -0.018563" quat="0.996978 0.0772508 -0.00231124 -0.00788787" mass="0.1212" diaginertia="2.90762e-05 3.34115e-05 3.79286e-05"/>
          <joint name="right_sho_roll" range="-90.00 20.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
          <geom name="right_shoulder_col" type="sphere" pos="-0.011709 -0.0026637 -0.01987" size="0.03117"/>
          <body name="right_sho_yaw_link" pos="0 -0.027 -0.019" quat="0.707107 0.707107 0 0">
            <inertial pos="0 0 0.0219761" quat="0.707107 0 0.707107 0" mass="0.0172" diaginertia="4.73924e-06 7.62509e-06 1.10453e-05"/>
            <joint name="right_sho_yaw" range="-150.00 150.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
            <geom name="right_upper_arm_col" type="capsule" fromto="0 0 0 0 0 0.045" size="0.018"/>
            <body name="right_elbow_roll_link" pos="0 0.019 0.0606" quat="0.707107 -0.707107 0 0">
              <inertial pos="-0.0119205 -0.0029885 -0.018563" quat="0.996978 0.0772508 -0.00231124 -0.00788787" mass="0.1212" diaginertia="2.90762e-05 3.34115e-05 3.79286e-05"/>
              <joint name="right_elbow_roll" range="-110.00 140.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
              <geom name="right_elbow_col" type="sphere" pos="-0.011709 -0.0026637 -0.019869" size="0.03117"/>
              <body name="right_elbow_yaw_link" pos="0 -0.027 -0.019" quat="0.707107 0.707107 0 0">
                <inertial pos="0.00116401 -4.05998e-08 0.0253225" quat="0.299085 -0.299085 0.64074 0.64074" mass="0.0229" diaginertia="1.01997e-05 1.1604e-05 1.98383e-05"/>
                <joint name="right_elbow_yaw" range="-150.00 150.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                <geom name="right_forearm_col" type="capsule" fromto="0 0 0 0 0 0.03" size="0.018"/>
                <body name="right_wrist_pitch_link" pos="0.0237 0 0.0536" quat="-0.5 0.5 -0.5 0.5">
                  <inertial pos="0.000420069 0.011752 -0.0248986" quat="0.437622 0.561571 -0.484642 -0.508179" mass="0.1261" diaginertia="3.19683e-05 3.47956e-05 4.11411e-05"/>
                  <joint name="right_wrist_pitch" range="-110.00 80.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                  <geom name="right_wrist_col" type="sphere" pos="-0.00085363 0.011719 -0.024337" size="0.03116"/>
                  <body name="right_wrist_roll_link" pos="0.019 0 -0.027" quat="0.707107 0 0.707107 0">
                    <inertial pos="0.00371326 -0.0421356 -0.0184869" quat="0.605723 0.365811 -0.606107 0.363203" mass="0.0395" diaginertia="1.34766e-05 2.43252e-05 2.583e-05"/>
                    <joint name="right_wrist_roll" range="-80.00 110.00" damping="0.12" armature="0.0042" frictionloss="0.292"/>
                    <geom name="right_hand_col" type="box" pos="0.0045 -0.02325 -0.019" size="0.025 0.03375 0.037"/>
                    <site name="right_ee_center" pos="0.0045 -0.057 -0.019"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- Bodies joined through a servo case whose primitives overlap by construction (2 joints apart). -->
    <exclude body1="left_sho_yaw_link" body2="left_elbow_yaw_link"/>
    <exclude body1="left_elbow_yaw_link" body2="left_wrist_roll_link"/>
    <exclude body1="right_sho_yaw_link" body2="right_elbow_yaw_link"/>
    <exclude body1="right_elbow_yaw_link" body2="right_wrist_roll_link"/>
    <!-- The torso sits on the waist mechanism and the head on the neck: their boxes (bounding boxes of the
         upstream meshes, and the head's estimate) overlap as the waist and neck turn. Upstream excludes these
         too. -->
    <exclude body1="torso" body2="waist_link"/>
    <exclude body1="torso" body2="head"/>
  </contact>
  <actuator>
    <position name="neck_yaw_act" joint="neck_yaw" kp="14.18" forcerange="-1.089 1.089"/>
    <position name="neck_pitch_act" joint="neck_pitch" kp="11.72" forcerange="-0.99 0.99"/>
    <position name="waist_roll_act" joint="waist_roll" kp="68.88" forcerange="-3.394 3.394"/>
    <position name="waist_yaw_act" joint="waist_yaw" kp="135" forcerange="-4.752 4.752"/>
    <position name="left_hip_pitch_act" joint="left_hip_pitch" kp="16.41" forcerange="-1.74 1.74"/>
    <position name="left_hip_roll_act" joint="left_hip_roll" kp="16.41" forcerange="-1.74 1.74"/>
    <position name="left_hip_yaw_act" joint="left_hip_yaw" kp="15.95" forcerange="-1.155 1.155"/>
    <position name="left_knee_act" joint="left_knee" kp="21.09" forcerange="-1.86 1.86"/>
    <position name="left_ank_roll_act" joint="left_ank_roll" kp="16.41" forcerange="-1.45 1.45"/>
    <position name="left_ank_pitch_act" joint="left_ank_pitch" kp="21.09" forcerange="-1.86 1.86"/>
    <position name="right_hip_pitch_act" joint="right_hip_pitch" kp="16.41" forcerange="-1.74 1.74"/>
    <position name="right_hip_roll_act" joint="right_hip_roll" kp="16.41" forcerange="-1.74 1.74"/>
    <position name="right_hip_yaw_act" joint="right_hip_yaw" kp="15.95" forcerange="-1.155 1.155"/>
    <position name="right_knee_act" joint="right_knee" kp="21.09" forcerange="-1.86 1.86"/>
    <position name="right_ank_roll_act" joint="right_ank_roll" kp="16.41" forcerange="-1.45 1.45"/>
    <position name="right_ank_pitch_act" joint="right_ank_pitch" kp="21.09" forcerange="-1.86 1.86"/>
    <position name="left_sho_pitch_act" joint="left_sho_pitch" kp="5.469" forcerange="-1.45 1.45"/>
    <position name="left_sho_roll_act" joint="left_sho_roll" kp="2.734" forcerange="-1.55 1.55"/>
    <position name="left_sho_yaw_act" joint="left_sho_yaw" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="left_elbow_roll_act" joint="left_elbow_roll" kp="2.734" forcerange="-1.55 1.55"/>
    <position name="left_elbow_yaw_act" joint="left_elbow_yaw" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="left_wrist_pitch_act" joint="left_wrist_pitch" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="left_wrist_roll_act" joint="left_wrist_roll" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="right_sho_pitch_act" joint="right_sho_pitch" kp="5.469" forcerange="-1.45 1.45"/>
    <position name="right_sho_roll_act" joint="right_sho_roll" kp="2.734" forcerange="-1.55 1.55"/>
    <position name="right_sho_yaw_act" joint="right_sho_yaw" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="right_elbow_roll_act" joint="right_elbow_roll" kp="2.734" forcerange="-1.55 1.55"/>
    <position name="right_elbow_yaw_act" joint="right_elbow_yaw" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="right_wrist_pitch_act" joint="right_wrist_pitch" kp="5.469" forcerange="-1.55 1.55"/>
    <position name="right_wrist_roll_act" joint="right_wrist_roll" kp="5.469" forcerange="-1.55 1.55"/>
  </actuator>
</mujoco>
