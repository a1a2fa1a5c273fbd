<!--
  ROBOTIS OP3 for embody, written for this project (not a copy of any upstream file).

  Kinematics (body positions, joint names, axes and signs), masses, centres of mass and inertias are
  the numbers of MuJoCo Menagerie's robotis_op3 (Apache-2.0, ROBOTIS OP3 CAD); tests/test_robot_op3_frames.py
  checks every body frame against that model within 1 mm. Collision geometry is primitives fitted to
  the bounding boxes of Menagerie's simplified convex meshes (boxes for torso, head, hips and ankles,
  capsules for arm and leg segments, the two foot pads as in Menagerie), good enough for self-collision
  checks and cheap to simulate. Joint ranges are the mechanical envelope (see configs/robots/op3.yaml and
  docs/robots.md): the stock motion file's observed envelope widened by 20 deg, clipped to +-180 deg;
  the YAML's servo limits lie 10 deg inside them. Angles in degrees.
-->
<mujoco model="op3">
  <compiler angle="degree" autolimits="true"/>
  <!-- 4 ms steps: the position loops (kp/armature, about 3.4 Hz) and the contacts (time constant 8 ms =
       2 steps) stay well resolved; validation replays at this timestep (see docs/robots.md). -->
  <option timestep="0.004" integrator="implicitfast" iterations="20" ls_iterations="10"/>

  <default>
    <!-- XM430-W350 through its 353.5:1 gear: reflected rotor inertia, back-EMF as viscous damping,
         Coulomb friction. With the force limit below this is the motor's torque-speed line: stall
         4.1 N m, no-load speed 4.1 / 0.851 = 4.82 rad/s (46 rpm), both the datasheet's at 12 V.
         (Menagerie's 1.084 with its +-5 N m limit gives 4.6 rad/s; with the datasheet's 4.1 N m it
         would stall at 3.78 rad/s, hardly above the YAML's 3.6 rad/s max_velocity.) -->
    <joint damping="0.851" armature="0.045" frictionloss="0.03"/>
    <geom contype="1" conaffinity="1" group="3" rgba="0.42 0.45 0.52 1" solref="0.008 1"/>
    <!-- Position loop: kp 21.1 N m/rad; torque limited to the 4.1 N m stall torque at 12 V. -->
    <position kp="21.1" inheritrange="1" forcerange="-4.1 4.1"/>
    <site group="5" type="sphere" size="0.005"/>
    <default class="foot">
      <geom type="box" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <!-- For the eye only: the renderer (sim/render.py) attaches this model's visual meshes to the bodies of
       the same names when the file is present (Menagerie installed: the `menagerie` extra or
       MENAGERIE_ROOT), else it draws the collision primitives. Kinematics and contacts stay these. -->
  <custom>
    <text name="embody_visual" data="menagerie:robotis_op3/op3.xml"/>
  </custom>

  <worldbody>
    <body name="body_link" pos="0 0 0.3">
      <inertial pos="-0.01501 0.00013 0.06582" quat="0.704708 0.704003 0.0667707 -0.0575246" mass="1.34928" diaginertia="0.00341264 0.00316574 0.00296931"/>
      <freejoint name="root"/>
      <geom name="body_col" type="box" pos="-0.0161 -0 0.0682" size="0.0561 0.0646 0.0728"/>
      <site name="torso"/>
      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <inertial pos="0.00233 0 0.00823" quat="0.663575 0.663575 0.244272 -0.244272" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06"/>
        <joint name="head_pan" axis="0 0 1" range="-100 100"/>
        <geom name="head_pan_col" type="box" pos="0.0037 -0 0.0155" size="0.0163 0.021 0.0155"/>
        <body name="head_tilt_link" pos="0.01 0.019 0.0285">
          <inertial pos="0.0023 -0.01863 0.0277" quat="0.997312 0.00973825 0.0726131 -0.00102702" mass="0.13631" diaginertia="0.000107452 8.72266e-05 4.39413e-05"/>
          <joint name="head_tilt" axis="0 -1 0" range="-137 39"/>
          <geom name="head_tilt_col" type="box" pos="0 -0.019 0.0275" size="0.0163 0.047 0.0388"/>
          <camera name="egocentric" pos="0.01425 -0.019 0.04975" fovy="43.3" euler="0.0 -1.570796 -1.570796"/>
        </body>
      </body>
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <inertial pos="0 0.00823 -0.00233" quat="0.244272 0.663575 0.244272 0.663575" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06"/>
        <joint name="l_sho_pitch" axis="0 1 0" range="-175 157"/>
        <geom name="l_sho_pitch_col" type="box" pos="0 0.0155 -0.0037" size="0.021 0.0155 0.0163"/>
        <body name="l_sho_roll_link" pos="0.019 0.0285 -0.01">
          <inertial pos="-0.01844 0.04514 0.00028" quat="0.501853 0.50038 -0.498173 0.499588" mass="0.17758" diaginertia="0.000234742 0.00022804 3.04183e-05"/>
          <joint name="l_sho_roll" axis="-1 0 0" range="-125 106"/>
          <geom name="l_sho_roll_col" type="capsule" fromto="-0.0168 0.0066 0.0007 -0.0168 0.0838 0.0007" size="0.0179"/>
          <body name="l_el_link" pos="0 0.0904 -0.0001">
            <inertial pos="-0.019 0.07033 0.0038" quat="0.483289 0.51617 -0.51617 0.483289" mass="0.04127" diaginertia="6.8785e-05 6.196e-05 1.2065e-05"/>
            <joint name="l_el" axis="1 0 0" range="-168 25"/>
            <geom name="l_el_col" type="capsule" fromto="-0.019 0.0152 0 -0.019 0.1288 0" size="0.0177"/>
          </body>
        </body>
      </body>
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <inertial pos="0 -0.00823 -0.00233" quat="-0.244272 0.663575 -0.244272 0.663575" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06"/>
        <joint name="r_sho_pitch" axis="0 -1 0" range="-157 180"/>
        <geom name="r_sho_pitch_col" type="box" pos="-0 -0.0155 -0.0037" size="0.021 0.0155 0.0163"/>
        <body name="r_sho_roll_link" pos="0.019 -0.0285 -0.01">
          <inertial pos="-0.01844 -0.04514 0.00028" quat="0.50038 0.501853 -0.499588 0.498173" mass="0.17758" diaginertia="0.000234742 0.00022804 3.04183e-05"/>
          <joint name="r_sho_roll" axis="-1 0 0" range="-106 124"/>
          <geom name="r_sho_roll_col" type="capsule" fromto="-0.0167 -0.0838 0.0007 -0.0167 -0.0066 0.0007" size="0.0179"/>
          <body name="r_el_link" pos="0 -0.0904 -0.0001">
            <inertial pos="-0.019 -0.07033 0.0038" quat="0.51617 0.483289 -0.483289 0.51617" mass="0.04127" diaginertia="6.8785e-05 6.196e-05 1.2065e-05"/>
            <joint name="r_el" axis="1 0 0" range="-22 168"/>
            <geom name="r_el_col" type="capsule" fromto="-0.019 -0.1291 -0 -0.019 -0.0152 -0" size="0.0177"/>
          </body>
        </body>
      </body>
      <body name="l_hip_yaw_link" pos="0 0.035 0">
        <inertial pos="-0.00157 0 -0.00774" quat="0.499041 0.500957 0.500957 0.499041" mass="0.01181" diaginertia="4.3e-06 4.12004e-06 1.50996e-06"/>
        <joint name="l_hip_yaw" axis="0 0 -1" range="-33 33"/>
        <geom name="l_hip_yaw_col" type="box" pos="-0.0015 -0 -0.0155" size="0.0225 0.0125 0.0155"/>
        <body name="l_hip_roll_link" pos="-0.024 0 -0.0285">
          <inertial pos="0.00388 0.00028 -0.01214" quat="0.502657 0.490852 0.498494 0.507842" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05"/>
          <joint name="l_hip_roll" axis="-1 0 0" range="-46 20"/>
          <geom name="l_hip_roll_col" type="box" pos="0.0039 0.0022 -0.012" size="0.0399 0.0212 0.0232"/>
          <body name="l_hip_pitch_link" pos="0.0241 0.019 0">
            <inertial pos="0.00059 -0.01901 -0.08408" quat="0.999682 0.0246915 0.00447825 -0.002482" mass="0.11543" diaginertia="0.000104996 9.63044e-05 2.47492e-05"/>
            <joint name="l_hip_pitch" axis="0 1 0" range="-132 48"/>
            <geom name="l_hip_pitch_col" type="capsule" fromto="0.0004 -0.0188 -0.1025 0.0004 -0.0188 -0.0164" size="0.0189"/>
            <body name="l_knee_link" pos="0 0 -0.11015">
              <inertial pos="0 -0.02151 -0.055" mass="0.04015" diaginertia="3.715e-05 2.751e-05 1.511e-05"/>
              <joint name="l_knee" axis="0 1 0" range="-20 163"/>
              <geom name="l_knee_col" type="capsule" fromto="-0 -0.02 -0.0943 -0 -0.02 -0.0157" size="0.0182"/>
              <body name="l_ank_pitch_link" pos="0 0 -0.11">
                <inertial pos="-0.02022 -0.01872 0.01214" quat="0.490852 0.502657 0.507842 0.498494" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05"/>
                <joint name="l_ank_pitch" axis="0 -1 0" range="-48 124"/>
                <geom name="l_ank_pitch_col" type="box" pos="-0.0206 -0.0168 0.012" size="0.0395 0.0212 0.0232"/>
                <body name="l_ank_roll_link" pos="-0.0241 -0.019 0">
                  <inertial pos="0.02373 0.01037 -0.0276" quat="0.0078515 0.707601 0.0113965 0.706477" mass="0.06934" diaginertia="0.000115818 7.87135e-05 4.03389e-05"/>
                  <joint name="l_ank_roll" axis="1 0 0" range="-89 33"/>
                  <geom class="foot" pos="0.024 0.013 -0.0265" size="0.0635 0.028 0.004"/>
                  <geom class="foot" pos="0.024 0.0125 -0.0265" size="0.057 0.039 0.004"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="0 -0.035 0">
        <inertial pos="-0.00157 0 -0.00774" quat="0.499041 0.500957 0.500957 0.499041" mass="0.01181" diaginertia="4.3e-06 4.12004e-06 1.50996e-06"/>
        <joint name="r_hip_yaw" axis="0 0 -1" range="-33 33"/>
        <geom name="r_hip_yaw_col" type="box" pos="-0.0015 -0 -0.0155" size="0.0225 0.0125 0.0155"/>
        <body name="r_hip_roll_link" pos="-0.024 0 -0.0285">
          <inertial pos="0.00388 -0.00028 -0.01214" quat="0.507842 0.498494 0.490852 0.502657" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05"/>
          <joint name="r_hip_roll" axis="-1 0 0" range="-20 46"/>
          <geom name="r_hip_roll_col" type="box" pos="0.0039 -0.0022 -0.012" size="0.0399 0.0212 0.0232"/>
          <body name="r_hip_pitch_link" pos="0.0241 -0.019 0">
            <inertial pos="0.00059 0.01901 -0.08408" quat="0.999682 -0.0246915 0.00447825 0.002482" mass="0.11543" diaginertia="0.000104996 9.63044e-05 2.47492e-05"/>
            <joint name="r_hip_pitch" axis="0 -1 0" range="-48 132"/>
            <geom name="r_hip_pitch_col" type="capsule" fromto="0.0004 0.0188 -0.1024 0.0004 0.0188 -0.0165" size="0.0190"/>
            <body name="r_knee_link" pos="0 0 -0.11015">
              <inertial pos="0 0.02151 -0.055" mass="0.04015" diaginertia="3.715e-05 2.751e-05 1.511e-05"/>
              <joint name="r_knee" axis="0 -1 0" range="-162 20"/>
              <geom name="r_knee_col" type="capsule" fromto="0 0.02 -0.0943 0 0.02 -0.0157" size="0.0182"/>
              <body name="r_ank_pitch_link" pos="0 0 -0.11">
                <inertial pos="-0.02022 0.01872 0.01214" quat="0.498494 0.507842 0.502657 0.490852" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05"/>
                <joint name="r_ank_pitch" axis="0 1 0" range="-124 49"/>
                <geom name="r_ank_pitch_col" type="box" pos="-0.0202 0.0167 0.012" size="0.0399 0.0213 0.0232"/>
                <body name="r_ank_roll_link" pos="-0.0241 0.019 0">
                  <inertial pos="0.02373 -0.01037 -0.0276" quat="-0.0078515 0.707601 -0.0113965 0.706477" mass="0.06934" diaginertia="0.000115818 7.87135e-05 4.03389e-05"/>
                  <joint name="r_ank_roll" axis="1 0 0" range="-33 89"/>
                  <geom class="foot" pos="0.024 -0.013 -0.0265" size="0.0635 0.028 0.004"/>
                  <geom class="foot" pos="0.024 -0.0125 -0.0265" size="0.057 0.039 0.004"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- Hip yaw and hip pitch housings overlap by construction (as in Menagerie). -->
    <exclude body1="l_hip_yaw_link" body2="l_hip_pitch_link"/>
    <exclude body1="r_hip_yaw_link" body2="r_hip_pitch_link"/>
  </contact>

  <actuator>
    <position name="head_pan_act" joint="head_pan"/>
    <position name="head_tilt_act" joint="head_tilt"/>
    <position name="l_sho_pitch_act" joint="l_sho_pitch"/>
    <position name="l_sho_roll_act" joint="l_sho_roll"/>
    <position name="l_el_act" joint="l_el"/>
    <position name="r_sho_pitch_act" joint="r_sho_pitch"/>
    <position name="r_sho_roll_act" joint="r_sho_roll"/>
    <position name="r_el_act" joint="r_el"/>
    <position name="l_hip_yaw_act" joint="l_hip_yaw"/>
    <position name="l_hip_roll_act" joint="l_hip_roll"/>
    <position name="l_hip_pitch_act" joint="l_hip_pitch"/>
    <position name="l_knee_act" joint="l_knee"/>
    <position name="l_ank_pitch_act" joint="l_ank_pitch"/>
    <position name="l_ank_roll_act" joint="l_ank_roll"/>
    <position name="r_hip_yaw_act" joint="r_hip_yaw"/>
    <position name="r_hip_roll_act" joint="r_hip_roll"/>
    <position name="r_hip_pitch_act" joint="r_hip_pitch"/>
    <position name="r_knee_act" joint="r_knee"/>
    <position name="r_ank_pitch_act" joint="r_ank_pitch"/>
    <position name="r_ank_roll_act" joint="r_ank_roll"/>
  </actuator>
</mujoco>
