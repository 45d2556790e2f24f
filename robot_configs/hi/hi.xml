<mujoco model="hi">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.005" integrator="implicitfast" solver="Newton" iterations="20" ls_iterations="10" cone="pyramidal" />
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1" />
  </visual>
  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" />
    <default class="foot">
      <geom contype="2" conaffinity="3" rgba="0.8 0.8 0.85 1" group="3" />
    </default>
    <default class="body">
      <geom contype="0" conaffinity="1" rgba="0.8 0.8 0.85 1" group="3" />
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0" />
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2" />
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" />
    <texture name="sky" type="skybox" builtin="gradient" width="256" height="1536" rgb1="0.55 0.7 0.85" rgb2="0.1 0.12 0.15" />
    <material name="visual_left" rgba="0.9 0.45 0.2 1" specular="0.3" />
    <material name="visual_right" rgba="0.2 0.5 0.9 1" specular="0.3" />
    <material name="visual_body" rgba="0.82 0.83 0.86 1" specular="0.3" />
    <material name="visual_motor" rgba="0.22 0.23 0.26 1" specular="0.3" />
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 4" dir="0 0 -1" diffuse="0.7 0.7 0.7" />
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0" condim="3" />
    <body name="pelvis" pos="0 0 0.600000">
      <freejoint name="root" />
      <inertial pos="1.2e-06 3.4e-05 -0.049561" mass="1.5958" fullinertia="0.0027667 0.001617 0.0021703 7.1e-06 -1e-07 -2.6e-06" />
      <geom name="pelvis_body0" class="body" type="box" size="0.045 0.055 0.045" pos="0 0 -0.05" />
      <geom name="pelvis_visual0" class="visual" type="box" material="visual_body" size="0.045 0.055 0.045" pos="0 0 -0.05" />
      <geom name="pelvis_visual1" class="visual" type="cylinder" material="visual_motor" size="0.035" fromto="-0.0286 0.0016 0 -0.0286 0.0016 0.03" />
      <body name="l_hip_pitch_link" pos="0 0.0575 -0.0553">
        <joint name="l_hip_pitch" axis="0 1 0" range="-1.6 1.6" armature="0.01" damping="0.1" frictionloss="0" />
        <inertial pos="0.0001203 0.0399259 0" mass="0.665545" fullinertia="0.0004708 0.0004388 0.000473 0 0 0" />
        <geom name="l_hip_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.032" fromto="0 0.005 0 0 0.06 0" />
        <body name="l_hip_roll_link" pos="0.02725 0.042 0">
          <joint name="l_hip_roll" axis="1 0 0" range="-0.25 0.6" armature="0.01" damping="0.1" frictionloss="0" />
          <inertial pos="-0.027804 0 -0.0756606" mass="0.7871145" fullinertia="0.0013399 0.0015491 0.0006846 0 2.98e-05 0" />
          <geom name="l_hip_roll_link_body0" class="body" type="box" size="0.03 0.035 0.03" pos="-0.03 0 -0.09" />
          <geom name="l_hip_roll_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="-0.03 0 0 0.03 0 0" />
          <geom name="l_hip_roll_link_visual1" class="visual" type="capsule" material="visual_left" size="0.034" fromto="-0.027 0 -0.035 -0.027 0 -0.11" />
          <body name="l_hip_yaw_link" pos="-0.02725 0 -0.123">
            <joint name="l_hip_yaw" axis="0 0 1" range="-1.2 1.2" armature="0.01" damping="0.1" frictionloss="0" />
            <inertial pos="0 -0.0018622 -0.0367228" mass="0.2132463" fullinertia="0.0003791 0.0002268 0.0002474 0 0 -1.58e-05" />
            <geom name="l_hip_yaw_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="0 0 0 0 0 -0.05" />
            <body name="l_knee_link" pos="0 0.00375 -0.069">
              <joint name="l_knee" axis="0 1 0" range="0 2.23" armature="0.01" damping="0.1" frictionloss="0" />
              <inertial pos="0.0018338 -0.0030441 -0.0596583" mass="1.4585536" fullinertia="0.0055481 0.0056259 0.0007844 1.9e-06 0.0001383 -5.5e-05" />
              <geom name="l_knee_link_foot0" class="foot" type="box" size="0.03 0.03 0.105" pos="0 0 -0.07" />
              <geom name="l_knee_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.034" fromto="0 -0.033 0 0 0.033 0" />
              <geom name="l_knee_link_visual1" class="visual" type="capsule" material="visual_left" size="0.03" fromto="0 0 -0.035 0 0.003 -0.175" />
              <body name="l_ankle_pitch_link" pos="0 0.00475 -0.2">
                <joint name="l_ankle_pitch" axis="0 1 0" range="-1 0.75" armature="0.01" damping="0.1" frictionloss="0" />
                <inertial pos="0 -0.0085004 0" mass="0.0089231" fullinertia="2e-07 1e-06 1e-06 0 0 0" />
                <geom name="l_ankle_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.018" fromto="0 -0.025 0 0 0.025 0" />
                <body name="l_foot_link" pos="0.015125 -0.0085 0">
                  <joint name="l_ankle_roll" axis="1 0 0" range="-0.8 0.8" armature="0.01" damping="0.1" frictionloss="0" />
                  <inertial pos="0.002161 1.16e-05 -0.0230112" mass="0.4035208" fullinertia="0.0002216 0.0009975 0.0011866 8e-07 1.62e-05 0" />
                  <geom name="l_foot_link_foot0" class="foot" type="box" size="0.0875 0.04 0.01" pos="0.0025 0 -0.02" />
                  <geom name="l_foot_link_visual0" class="visual" type="box" material="visual_left" size="0.0875 0.04 0.01" pos="0.0025 0 -0.02" />
                  <site name="l_foot_site" pos="0.0025 0 -0.03" size="0.01" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_pitch_link" pos="0 -0.0575 -0.0553">
        <joint name="r_hip_pitch" axis="0 1 0" range="-1.6 1.6" armature="0.01" damping="0.1" frictionloss="0" />
        <inertial pos="0.0001203 -0.039926 0" mass="0.66555" fullinertia="0.0004708 0.0004388 0.000473 0 0 0" />
        <geom name="r_hip_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.032" fromto="0 -0.005 0 0 -0.06 0" />
        <body name="r_hip_roll_link" pos="0.02725 -0.042 0">
          <joint name="r_hip_roll" axis="1 0 0" range="-0.6 0.25" armature="0.01" damping="0.1" frictionloss="0" />
          <inertial pos="-0.027804 0 -0.0756606" mass="0.7871145" fullinertia="0.0013399 0.0015491 0.0006846 0 2.98e-05 0" />
          <geom name="r_hip_roll_link_body0" class="body" type="box" size="0.03 0.035 0.03" pos="-0.03 0 -0.09" />
          <geom name="r_hip_roll_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="-0.03 0 0 0.03 0 0" />
          <geom name="r_hip_roll_link_visual1" class="visual" type="capsule" material="visual_right" size="0.034" fromto="-0.027 0 -0.035 -0.027 0 -0.11" />
          <body name="r_hip_yaw_link" pos="-0.02725 0 -0.123">
            <joint name="r_hip_yaw" axis="0 0 1" range="-1.2 1.2" armature="0.01" damping="0.1" frictionloss="0" />
            <inertial pos="0 0.0018622 -0.0367228" mass="0.2132463" fullinertia="0.0003791 0.0002268 0.0002474 0 0 1.58e-05" />
            <geom name="r_hip_yaw_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="0 0 0 0 0 -0.05" />
            <body name="r_knee_link" pos="0 -0.00375 -0.069">
              <joint name="r_knee" axis="0 1 0" range="0 2.23" armature="0.01" damping="0.1" frictionloss="0" />
              <inertial pos="0.0018341 0.0030218 -0.0596584" mass="1.4585564" fullinertia="0.0055481 0.0056259 0.0007844 -2e-06 0.0001382 5.27e-05" />
              <geom name="r_knee_link_foot0" class="foot" type="box" size="0.03 0.03 0.105" pos="0 0 -0.07" />
              <geom name="r_knee_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.034" fromto="0 -0.033 0 0 0.033 0" />
              <geom name="r_knee_link_visual1" class="visual" type="capsule" material="visual_right" size="0.03" fromto="0 0 -0.035 0 -0.003 -0.175" />
              <body name="r_ankle_pitch_link" pos="0 -0.00475 -0.2">
                <joint name="r_ankle_pitch" axis="0 1 0" range="-1 0.75" armature="0.01" damping="0.1" frictionloss="0" />
                <inertial pos="0 0.0084996 0" mass="0.0089231" fullinertia="2e-07 1e-06 1e-06 0 0 0" />
                <geom name="r_ankle_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.018" fromto="0 -0.025 0 0 0.025 0" />
                <body name="r_foot_link" pos="0.015125 0.0085 0">
                  <joint name="r_ankle_roll" axis="1 0 0" range="-0.8 0.8" armature="0.01" damping="0.1" frictionloss="0" />
                  <inertial pos="0.002168 4.3e-06 -0.0230112" mass="0.4035208" fullinertia="0.0002216 0.0009975 0.0011866 2e-07 1.62e-05 0" />
                  <geom name="r_foot_link_foot0" class="foot" type="box" size="0.0875 0.04 0.01" pos="0.0025 0 -0.02" />
                  <geom name="r_foot_link_visual0" class="visual" type="box" material="visual_right" size="0.0875 0.04 0.01" pos="0.0025 0 -0.02" />
                  <site name="r_foot_site" pos="0.0025 0 -0.03" size="0.01" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="torso" pos="-0.028589 0.0015934 0.2183">
        <joint name="waist_yaw" axis="0 0 1" range="-0.5 0.5" armature="0.01" damping="0.1" frictionloss="0" />
        <inertial pos="0.0259087 -0.0015142 -0.0707803" mass="4.2751522" fullinertia="0.0576049 0.0457651 0.0212488 -1.59e-05 0.0004045 2.6e-06" />
        <geom name="torso_body0" class="body" type="box" size="0.06 0.12 0.14" pos="0.03 0 -0.07" />
        <geom name="torso_visual0" class="visual" type="box" material="visual_body" size="0.06 0.1 0.14" pos="0.03 0 -0.07" />
        <geom name="torso_visual1" class="visual" type="cylinder" material="visual_motor" size="0.022" fromto="0.03 0 0.07 0.03 0 0.1" />
        <geom name="torso_visual2" class="visual" type="sphere" material="visual_body" size="0.065" pos="0.035 0 0.155" />
        <geom name="torso_visual3" class="visual" type="box" material="visual_motor" size="0.01 0.045 0.0175" pos="0.095 0 0.16" />
        <site name="imu" pos="0 0 0" size="0.01" />
        <body name="l_shoulder_pitch_link" pos="0.028589 0.11796 0.0077">
          <joint name="l_shoulder_pitch" axis="0 1 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
          <inertial pos="0.0008423 0.032655 -1.71e-05" mass="0.31428" fullinertia="0.0001801 0.0001495 0.0001989 -2.6e-06 0 -2e-07" />
          <geom name="l_shoulder_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="0 -0.015 0 0 0.065 0" />
          <body name="l_shoulder_roll_link" pos="0.02325 0.04 0">
            <joint name="l_shoulder_roll" axis="1 0 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
            <inertial pos="-0.0206921 0 -0.0556139" mass="0.2830876" fullinertia="0.000276 0.0003344 0.0001742 0 -2.75e-05 0" />
            <geom name="l_shoulder_roll_link_visual0" class="visual" type="capsule" material="visual_left" size="0.027" fromto="-0.023 0 -0.025 -0.023 0 -0.09" />
            <body name="l_upper_arm_link" pos="-0.023 0 -0.0935" quat="0.7071227 0 0 0.707090862">
              <joint name="l_upper_arm_yaw" axis="0 0 1" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
              <inertial pos="0.0009891 0 -0.0297051" mass="0.285277" fullinertia="0.0001467 0.0001622 0.0001363 0 1.2e-06 0" />
              <geom name="l_upper_arm_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.025" fromto="0 0 0 0 0 -0.03" />
              <body name="l_elbow_link" pos="-0.0005 0 -0.034">
                <joint name="l_elbow" axis="1 0 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
                <inertial pos="0.0030579 0 -0.055614" mass="0.28309" fullinertia="0.000276 0.0003344 0.0001742 0 -2.75e-05 0" />
                <geom name="l_elbow_link_body0" class="body" type="box" size="0.025 0.025 0.025" pos="0 0 -0.067" />
                <geom name="l_elbow_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.026" fromto="-0.028 0 0 0.028 0 0" />
                <geom name="l_elbow_link_visual1" class="visual" type="capsule" material="visual_left" size="0.024" fromto="0 0 -0.03 0.0008 0 -0.09" />
                <body name="l_hand_link" pos="0.00075 0 -0.0935">
                  <joint name="l_wrist_yaw" axis="0 0 1" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
                  <inertial pos="0 0 -0.0275477" mass="0.0564393" fullinertia="2.85e-05 2.85e-05 6.3e-06 0 0 0" />
                  <geom name="l_hand_link_visual0" class="visual" type="box" material="visual_body" size="0.015 0.025 0.035" pos="0 0 -0.04" />
                  <site name="l_hand_site" pos="0 0 -0.05" size="0.01" />
                </body>
              </body>
            </body>
          </body>
        </body>
        <body name="r_shoulder_pitch_link" pos="0.028589 -0.12114 0.0077">
          <joint name="r_shoulder_pitch" axis="0 1 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
          <inertial pos="0.0008423 -0.032655 1.71e-05" mass="0.31428" fullinertia="0.0001801 0.0001495 0.0001989 2.6e-06 0 -2e-07" />
          <geom name="r_shoulder_pitch_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.03" fromto="0 0.015 0 0 -0.065 0" />
          <body name="r_shoulder_roll_link" pos="0.02325 -0.04 0">
            <joint name="r_shoulder_roll" axis="1 0 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
            <inertial pos="-0.0206921 0 -0.0556139" mass="0.2830876" fullinertia="0.000276 0.0003344 0.0001742 0 -2.75e-05 0" />
            <geom name="r_shoulder_roll_link_visual0" class="visual" type="capsule" material="visual_right" size="0.027" fromto="-0.023 0 -0.025 -0.023 0 -0.09" />
            <body name="r_upper_arm_link" pos="-0.023 0 -0.0935" quat="0.7071227 0 0 0.707090862">
              <joint name="r_upper_arm_yaw" axis="0 0 1" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
              <inertial pos="0.0009891 0 -0.0297051" mass="0.285277" fullinertia="0.0001467 0.0001622 0.0001363 0 1.2e-06 0" />
              <geom name="r_upper_arm_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.025" fromto="0 0 0 0 0 -0.03" />
              <body name="r_elbow_link" pos="-0.0005 0 -0.034">
                <joint name="r_elbow" axis="1 0 0" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
                <inertial pos="0.0030579 0 -0.0556139" mass="0.2830876" fullinertia="0.000276 0.0003344 0.0001742 0 -2.75e-05 0" />
                <geom name="r_elbow_link_body0" class="body" type="box" size="0.025 0.025 0.025" pos="0 0 -0.067" />
                <geom name="r_elbow_link_visual0" class="visual" type="cylinder" material="visual_motor" size="0.026" fromto="-0.028 0 0 0.028 0 0" />
                <geom name="r_elbow_link_visual1" class="visual" type="capsule" material="visual_right" size="0.024" fromto="0 0 -0.03 0.0008 0 -0.09" />
                <body name="r_hand_link" pos="0.00075 0 -0.0935">
                  <joint name="r_wrist_yaw" axis="0 0 1" range="-3.14 3.14" armature="0.01" damping="0.1" frictionloss="0" />
                  <inertial pos="0 0 -0.0275477" mass="0.0564393" fullinertia="2.85e-05 2.85e-05 6.3e-06 0 0 0" />
                  <geom name="r_hand_link_visual0" class="visual" type="box" material="visual_body" size="0.015 0.025 0.035" pos="0 0 -0.04" />
                  <site name="r_hand_site" pos="0 0 -0.05" size="0.01" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="l_hip_pitch" joint="l_hip_pitch" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1.5" forcerange="-24 24" />
    <general name="l_hip_roll" joint="l_hip_roll" gaintype="fixed" biastype="affine" gainprm="45" biasprm="0 -45 -1.5" forcerange="-24 24" />
    <general name="l_hip_yaw" joint="l_hip_yaw" gaintype="fixed" biastype="affine" gainprm="45" biasprm="0 -45 -1.5" forcerange="-24 24" />
    <general name="l_knee" joint="l_knee" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1.5" forcerange="-24 24" />
    <general name="l_ankle_pitch" joint="l_ankle_pitch" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1" forcerange="-24 24" />
    <general name="l_ankle_roll" joint="l_ankle_roll" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1" forcerange="-24 24" />
    <general name="r_hip_pitch" joint="r_hip_pitch" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1.5" forcerange="-24 24" />
    <general name="r_hip_roll" joint="r_hip_roll" gaintype="fixed" biastype="affine" gainprm="45" biasprm="0 -45 -1.5" forcerange="-24 24" />
    <general name="r_hip_yaw" joint="r_hip_yaw" gaintype="fixed" biastype="affine" gainprm="45" biasprm="0 -45 -1.5" forcerange="-24 24" />
    <general name="r_knee" joint="r_knee" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1.5" forcerange="-24 24" />
    <general name="r_ankle_pitch" joint="r_ankle_pitch" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1" forcerange="-24 24" />
    <general name="r_ankle_roll" joint="r_ankle_roll" gaintype="fixed" biastype="affine" gainprm="60" biasprm="0 -60 -1" forcerange="-24 24" />
    <general name="waist_yaw" joint="waist_yaw" gaintype="fixed" biastype="affine" gainprm="30" biasprm="0 -30 -1" forcerange="-24 24" />
    <general name="l_shoulder_pitch" joint="l_shoulder_pitch" gaintype="fixed" biastype="affine" gainprm="10" biasprm="0 -10 -0.3" forcerange="-17 17" />
    <general name="l_shoulder_roll" joint="l_shoulder_roll" gaintype="fixed" biastype="affine" gainprm="10" biasprm="0 -10 -0.3" forcerange="-17 17" />
    <general name="l_upper_arm_yaw" joint="l_upper_arm_yaw" gaintype="fixed" biastype="affine" gainprm="5" biasprm="0 -5 -0.2" forcerange="-17 17" />
    <general name="l_elbow" joint="l_elbow" gaintype="fixed" biastype="affine" gainprm="5" biasprm="0 -5 -0.2" forcerange="-17 17" />
    <general name="l_wrist_yaw" joint="l_wrist_yaw" gaintype="fixed" biastype="affine" gainprm="2" biasprm="0 -2 -0.1" forcerange="-17 17" />
    <general name="r_shoulder_pitch" joint="r_shoulder_pitch" gaintype="fixed" biastype="affine" gainprm="10" biasprm="0 -10 -0.3" forcerange="-17 17" />
    <general name="r_shoulder_roll" joint="r_shoulder_roll" gaintype="fixed" biastype="affine" gainprm="10" biasprm="0 -10 -0.3" forcerange="-17 17" />
    <general name="r_upper_arm_yaw" joint="r_upper_arm_yaw" gaintype="fixed" biastype="affine" gainprm="5" biasprm="0 -5 -0.2" forcerange="-17 17" />
    <general name="r_elbow" joint="r_elbow" gaintype="fixed" biastype="affine" gainprm="5" biasprm="0 -5 -0.2" forcerange="-17 17" />
    <general name="r_wrist_yaw" joint="r_wrist_yaw" gaintype="fixed" biastype="affine" gainprm="2" biasprm="0 -2 -0.1" forcerange="-17 17" />
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu" />
    <gyro name="imu_gyro" site="imu" />
    <accelerometer name="imu_acc" site="imu" />
    <velocimeter name="imu_linvel" site="imu" />
  </sensor>
  <keyframe>
    <key name="default" qpos="0 0 0.465114 1 0 0 0 -0.25 0 0 0.5 -0.25 0 -0.25 0 0 0.5 -0.25 0 0 0 0.1 0 -0.3 0 0 -0.1 0 -0.3 0" ctrl="-0.25 0 0 0.5 -0.25 0 -0.25 0 0 0.5 -0.25 0 0 0 0.1 0 -0.3 0 0 -0.1 0 -0.3 0" />
  </keyframe>
</mujoco>
