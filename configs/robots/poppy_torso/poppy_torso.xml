<!--
  Poppy Torso for embody, written for this project (not a copy of any upstream file).

  Kinematics (joint frames, axes), masses, centres of mass and full inertia tensors are the numbers
  of poppy-project/poppy-torso's Poppy_Torso.URDF (CC BY-SA 4.0), converted to MJCF bodies (URDF rpy
  -> quaternions). Collision geometry is primitives fitted to the bounding boxes of the Poppy Humanoid's
  "respondable" meshes for the same links (the upper bodies share their link frames); the head is a
  sphere (its box's corners would sweep into the shoulders when it turns), the stand a plain cylinder.
  Joint ranges are the hull of the URDF limits and pypot's angle_limit for each joint (see configs/robots/poppy_torso.yaml). The base is fixed to the world (a table-top torso).
  Angles in degrees.
-->
<mujoco model="poppy_torso">
  <compiler angle="degree" autolimits="true"/>
  <!-- 4 ms steps: the position loops (kp/armature, about 3.4 Hz) and the contacts (time constant 8 ms =
       2 steps) stay well resolved; validation replays at this timestep (see docs/robots.md). -->
  <option timestep="0.004" integrator="implicitfast" iterations="20" ls_iterations="10"/>

  <default>
    <joint frictionloss="0.02"/>
    <geom contype="1" conaffinity="1" group="3" rgba="0.85 0.85 0.82 1"/>
    <site group="5" type="sphere" size="0.005"/>
    <!-- MX-28 (stall 2.5 N m at 12 V) and AX-12A (1.5 N m) position loops: stiffness approximated, damping
         chosen for a ~50 ms servo time constant (damping / kp), as the OP3's XM430 model has. -->
    <default class="mx28">
      <joint damping="0.5" armature="0.01"/>
      <position kp="10" inheritrange="1" forcerange="-2.5 2.5"/>
    </default>
    <default class="ax12">
      <joint damping="0.2" armature="0.005"/>
      <position kp="4" inheritrange="1" forcerange="-1.5 1.5"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0">
      <inertial pos="-1e-05 0.024581 -0.012631" mass="0.304441" fullinertia="0.00044438 0.000485613 0.000421912 1.65487e-08 -3.86277e-09 2.15649e-05"/>
      <geom name="base_col" type="cylinder" pos="0 0 0.02" size="0.06 0.02" rgba="0.6 0.6 0.6 1"/>
      <body name="spine" pos="0 0 0.08965" quat="0.707076 0.707078 0.0065011 0.006501">
        <inertial pos="-0 0.028845 -0.010098" mass="0.0926815" fullinertia="3.84764e-05 2.73205e-05 3.26595e-05 -1.20593e-09 -2.38589e-10 1.4749e-06"/>
        <joint name="abs_z" class="mx28" axis="0 1 0" range="-80 80"/>
        <geom name="spine_col" type="box" pos="-0 0.046 -0.0114" size="0.0237 0.0469 0.0272"/>
        <body name="bust_motors" pos="0 0.07985 0.0028">
          <inertial pos="3.5e-05 0.010522 -0.017433" mass="0.158876" fullinertia="0.000100954 8.94288e-05 4.26226e-05 -3.89105e-07 9.7175e-08 -1.31738e-06"/>
          <joint name="bust_y" class="mx28" axis="-1 0 0" range="-67 27"/>
          <geom name="bust_motors_col" type="box" pos="0.0017 0.0133 -0.0204" size="0.0247 0.0253 0.043"/>
          <body name="chest" pos="0 0 0">
            <inertial pos="2e-06 0.051495 -0.010546" mass="0.262926" fullinertia="0.000154597 0.000750953 0.00068855 2.32304e-08 -2.4714e-08 1.5353e-06"/>
            <joint name="bust_x" class="mx28" axis="0 0 1" range="-40 40"/>
            <geom name="chest_col" type="box" pos="0 0.0362 -0.0178" size="0.064 0.0481 0.0427"/>
            <body name="neck" pos="0 0.084 0.005">
              <inertial pos="-0.001475 0.009285 3e-06" mass="0.00588497" fullinertia="7.25597e-07 2.33536e-06 2.57395e-06 -9.29944e-08 2.01438e-10 1.55384e-11"/>
              <joint name="head_z" class="ax12" axis="0 1 0" range="-100 100"/>
              <geom name="neck_col" type="box" pos="-0 0.0157 0" size="0.024 0.0157 0.0115"/>
              <body name="head" pos="0 0.02 0" quat="0.984808 -0.173648 0 0">
                <inertial pos="0.000558 0.032744 -0.013255" mass="0.188564" fullinertia="0.00035333 0.000384587 0.000396626 -2.17595e-07 4.10679e-06 -2.16656e-05"/>
                <joint name="head_y" class="ax12" axis="-1 0 0" range="-45 50"/>
                <geom name="head_col" type="sphere" pos="-0.0003 0.0402 -0.0154" size="0.058"/>
              </body>
            </body>
            <body name="l_shoulder" pos="0.0771 0.05 0.004" quat="0.707107 -0.707107 0 0">
              <inertial pos="0.010525 0.001798 -0.009152" mass="0.00843599" fullinertia="3.39607e-06 3.56726e-06 1.84635e-06 -4.79546e-08 2.95435e-08 1.00382e-08"/>
              <joint name="l_shoulder_y" class="mx28" axis="1 0 0" range="-120 155"/>
              <geom name="l_shoulder_col" type="box" pos="0.0206 0.0019 -0.0085" size="0.0206 0.0178 0.0235"/>
              <body name="l_shoulder_motor" pos="0.0284 0 0" quat="0 0.707107 0.707107 0">
                <inertial pos="0 0.012576 0.008598" mass="0.0828144" fullinertia="2.76486e-05 1.64428e-05 2.26416e-05 1.32208e-10 6.68898e-10 7.23402e-07"/>
                <joint name="l_shoulder_x" class="mx28" axis="0 0 1" range="-105 110"/>
                <geom name="l_shoulder_motor_col" type="box" pos="0 0.0154 0.0068" size="0.0193 0.0274 0.0248"/>
                <body name="l_upper_arm" pos="0 0.03625 0.0185">
                  <inertial pos="3.3e-05 0.062826 -0.010638" mass="0.168141" fullinertia="0.000280828 4.23294e-05 0.000275916 6.03219e-07 3.24531e-09 3.11053e-06"/>
                  <joint name="l_arm_z" class="mx28" axis="0 1 0" range="-105 105"/>
                  <geom name="l_upper_arm_col" type="capsule" fromto="0.0017 0.0261 -0.0111 0.0017 0.0969 -0.0111" size="0.0268"/>
                  <body name="l_forearm" pos="0 0.11175 -0.01">
                    <inertial pos="0.006915 0.107158 0.00499" mass="0.0486512" fullinertia="0.000185804 1.51053e-05 0.000182746 7.31763e-06 -9.00807e-08 -1.35878e-05"/>
                    <joint name="l_elbow_y" class="mx28" axis="1 0 0" range="-148 1"/>
                    <geom name="l_forearm_col" type="capsule" fromto="-0.0001 0.0104 -0.0007 -0.0001 0.1868 -0.0007" size="0.0266"/>
                  </body>
                </body>
              </body>
            </body>
            <body name="r_shoulder" pos="-0.0771 0.05 0.004" quat="0.707107 -0.707107 0 0">
              <inertial pos="-0.010497 0.001726 -0.009166" mass="0.0084819" fullinertia="3.40574e-06 3.57001e-06 1.85572e-06 4.4854e-08 -3.01047e-08 1.1602e-08"/>
              <joint name="r_shoulder_y" class="mx28" axis="-1 0 0" range="-155 120"/>
              <geom name="r_shoulder_col" type="box" pos="-0.0205 0.0019 -0.0085" size="0.0205 0.0177 0.0235"/>
              <body name="r_shoulder_motor" pos="-0.0284 0 0" quat="0 0.707107 -0.707107 0">
                <inertial pos="0 0.012576 0.008598" mass="0.0828144" fullinertia="2.76486e-05 1.64428e-05 2.26416e-05 1.32208e-10 6.68898e-10 7.23402e-07"/>
                <joint name="r_shoulder_x" class="mx28" axis="0 0 -1" range="-110 105"/>
                <geom name="r_shoulder_motor_col" type="box" pos="0 0.0154 0.0069" size="0.0193 0.0274 0.0247"/>
                <body name="r_upper_arm" pos="0 0.03625 0.0185">
                  <inertial pos="-3.3e-05 0.062826 -0.010638" mass="0.168141" fullinertia="0.000280828 4.23293e-05 0.000275916 -6.03128e-07 -3.86325e-09 3.11054e-06"/>
                  <joint name="r_arm_z" class="mx28" axis="0 1 0" range="-105 105"/>
                  <geom name="r_upper_arm_col" type="capsule" fromto="-0.0017 0.0261 -0.0112 -0.0017 0.0969 -0.0112" size="0.0269"/>
                  <body name="r_forearm" pos="0 0.11175 -0.01">
                    <inertial pos="-0.006916 0.107158 0.00499" mass="0.0486511" fullinertia="0.000185805 1.5106e-05 0.000182749 -7.32255e-06 9.10153e-08 -1.35866e-05"/>
                    <joint name="r_elbow_y" class="mx28" axis="-1 0 0" range="-1 148"/>
                    <geom name="r_forearm_col" type="capsule" fromto="-0.0001 0.0107 -0.0007 -0.0001 0.1866 -0.0007" size="0.0269"/>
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
    <!-- Coarse boxes overlap by construction around the neck and the waist; those clearances are kept by
         the joint limits instead. -->
    <exclude body1="spine" body2="chest"/>
    <exclude body1="chest" body2="head"/>
  </contact>

  <actuator>
    <position name="abs_z_act" joint="abs_z" class="mx28"/>
    <position name="bust_y_act" joint="bust_y" class="mx28"/>
    <position name="bust_x_act" joint="bust_x" class="mx28"/>
    <position name="head_z_act" joint="head_z" class="ax12"/>
    <position name="head_y_act" joint="head_y" class="ax12"/>
    <position name="l_shoulder_y_act" joint="l_shoulder_y" class="mx28"/>
    <position name="l_shoulder_x_act" joint="l_shoulder_x" class="mx28"/>
    <position name="l_arm_z_act" joint="l_arm_z" class="mx28"/>
    <position name="l_elbow_y_act" joint="l_elbow_y" class="mx28"/>
    <position name="r_shoulder_y_act" joint="r_shoulder_y" class="mx28"/>
    <position name="r_shoulder_x_act" joint="r_shoulder_x" class="mx28"/>
    <position name="r_arm_z_act" joint="r_arm_z" class="mx28"/>
    <position name="r_elbow_y_act" joint="r_elbow_y" class="mx28"/>
  </actuator>
</mujoco>
