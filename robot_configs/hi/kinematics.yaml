# Kinematic tree and mass properties of the Hi (2025, 23 DoF), re-derived from HighTorque's public model data.
# Joint axes, limits, gains and defaults live in robot.yaml; this file holds geometry and inertia only.
#
# origin: the link frame in its parent's frame (xyz in m, rpy in rad), i.e. where the joint sits.
# inertial: centre of mass in the link frame, mass (kg), inertia about the CoM [ixx, iyy, izz, ixy, ixz, iyz].
# collision: primitive boxes, full edge lengths, in the link frame. Group "foot" geoms touch the floor and
# each other; group "body" geoms touch only the floor (for fall and collision terms; no self-collision).
# sites: named points in the link frame (IMU, sole centres, hands).

links:
  - name: pelvis
    inertial: {pos: [1.2e-06, 3.4e-05, -0.049561], mass: 1.5958,
               inertia: [0.0027667, 0.001617, 0.0021703, 7.1e-06, -1.0e-07, -2.6e-06]}
    collision: [{group: body, size: [0.09, 0.11, 0.09], pos: [0, 0, -0.05]}]

  - name: l_hip_pitch_link
    parent: pelvis
    joint: l_hip_pitch
    origin: {xyz: [0, 0.0575, -0.0553]}
    inertial: {pos: [0.0001203, 0.0399259, 0], mass: 0.665545,
               inertia: [0.0004708, 0.0004388, 0.000473, 0, 0, 0]}
  - name: l_hip_roll_link
    parent: l_hip_pitch_link
    joint: l_hip_roll
    origin: {xyz: [0.02725, 0.042, 0]}
    inertial: {pos: [-0.027804, 0, -0.0756606], mass: 0.7871145,
               inertia: [0.0013399, 0.0015491, 0.0006846, 0, 2.98e-05, 0]}
    collision: [{group: body, size: [0.06, 0.07, 0.06], pos: [-0.03, 0, -0.09]}]
  - name: l_hip_yaw_link
    parent: l_hip_roll_link
    joint: l_hip_yaw
    origin: {xyz: [-0.02725, 0, -0.123]}
    inertial: {pos: [0, -0.0018622, -0.0367228], mass: 0.2132463,
               inertia: [0.0003791, 0.0002268, 0.0002474, 0, 0, -1.58e-05]}
  - name: l_knee_link
    parent: l_hip_yaw_link
    joint: l_knee
    origin: {xyz: [0, 0.00375, -0.069]}
    inertial: {pos: [0.0018338, -0.0030441, -0.0596583], mass: 1.4585536,
               inertia: [0.0055481, 0.0056259, 0.0007844, 1.9e-06, 0.0001383, -5.5e-05]}
    collision: [{group: foot, size: [0.06, 0.06, 0.21], pos: [0, 0, -0.07]}]
  - name: l_ankle_pitch_link
    parent: l_knee_link
    joint: l_ankle_pitch
    origin: {xyz: [0, 0.00475, -0.2]}
    inertial: {pos: [0, -0.0085004, 0], mass: 0.0089231, inertia: [2.0e-07, 1.0e-06, 1.0e-06, 0, 0, 0]}
  - name: l_foot_link
    parent: l_ankle_pitch_link
    joint: l_ankle_roll
    origin: {xyz: [0.015125, -0.0085, 0]}
    inertial: {pos: [0.002161, 1.16e-05, -0.0230112], mass: 0.4035208,
               inertia: [0.0002216, 0.0009975, 0.0011866, 8.0e-07, 1.62e-05, 0]}
    # The sole spans the four contact points of the reference model: x in [-0.085, 0.09], y in [-0.04, 0.04].
    collision: [{group: foot, size: [0.175, 0.08, 0.02], pos: [0.0025, 0, -0.02]}]
    sites: {l_foot_site: [0.0025, 0, -0.03]}

  - name: r_hip_pitch_link
    parent: pelvis
    joint: r_hip_pitch
    origin: {xyz: [0, -0.0575, -0.0553]}
    inertial: {pos: [0.0001203, -0.039926, 0], mass: 0.66555,
               inertia: [0.0004708, 0.0004388, 0.000473, 0, 0, 0]}
  - name: r_hip_roll_link
    parent: r_hip_pitch_link
    joint: r_hip_roll
    origin: {xyz: [0.02725, -0.042, 0]}
    inertial: {pos: [-0.027804, 0, -0.0756606], mass: 0.7871145,
               inertia: [0.0013399, 0.0015491, 0.0006846, 0, 2.98e-05, 0]}
    collision: [{group: body, size: [0.06, 0.07, 0.06], pos: [-0.03, 0, -0.09]}]
  - name: r_hip_yaw_link
    parent: r_hip_roll_link
    joint: r_hip_yaw
    origin: {xyz: [-0.02725, 0, -0.123]}
    inertial: {pos: [0, 0.0018622, -0.0367228], mass: 0.2132463,
               inertia: [0.0003791, 0.0002268, 0.0002474, 0, 0, 1.58e-05]}
  - name: r_knee_link
    parent: r_hip_yaw_link
    joint: r_knee
    origin: {xyz: [0, -0.00375, -0.069]}
    inertial: {pos: [0.0018341, 0.0030218, -0.0596584], mass: 1.4585564,
               inertia: [0.0055481, 0.0056259, 0.0007844, -2.0e-06, 0.0001382, 5.27e-05]}
    collision: [{group: foot, size: [0.06, 0.06, 0.21], pos: [0, 0, -0.07]}]
  - name: r_ankle_pitch_link
    parent: r_knee_link
    joint: r_ankle_pitch
    origin: {xyz: [0, -0.00475, -0.2]}
    inertial: {pos: [0, 0.0084996, 0], mass: 0.0089231, inertia: [2.0e-07, 1.0e-06, 1.0e-06, 0, 0, 0]}
  - name: r_foot_link
    parent: r_ankle_pitch_link
    joint: r_ankle_roll
    origin: {xyz: [0.015125, 0.0085, 0]}
    inertial: {pos: [0.002168, 4.3e-06, -0.0230112], mass: 0.4035208,
               inertia: [0.0002216, 0.0009975, 0.0011866, 2.0e-07, 1.62e-05, 0]}
    collision: [{group: foot, size: [0.175, 0.08, 0.02], pos: [0.0025, 0, -0.02]}]
    sites: {r_foot_site: [0.0025, 0, -0.03]}

  - name: torso
    parent: pelvis
    joint: waist_yaw
    origin: {xyz: [-0.028589, 0.0015934, 0.2183]}
    inertial: {pos: [0.0259087, -0.0015142, -0.0707803], mass: 4.2751522,
               inertia: [0.0576049, 0.0457651, 0.0212488, -1.59e-05, 0.0004045, 2.6e-06]}
    collision: [{group: body, size: [0.12, 0.24, 0.28], pos: [0.03, 0, -0.07]}]
    sites: {imu: [0, 0, 0]}

  - name: l_shoulder_pitch_link
    parent: torso
    joint: l_shoulder_pitch
    origin: {xyz: [0.028589, 0.11796, 0.0077]}
    inertial: {pos: [0.0008423, 0.032655, -1.71e-05], mass: 0.31428,
               inertia: [0.0001801, 0.0001495, 0.0001989, -2.6e-06, 0, -2.0e-07]}
  - name: l_shoulder_roll_link
    parent: l_shoulder_pitch_link
    joint: l_shoulder_roll
    origin: {xyz: [0.02325, 0.04, 0]}
    inertial: {pos: [-0.0206921, 0, -0.0556139], mass: 0.2830876,
               inertia: [0.000276, 0.0003344, 0.0001742, 0, -2.75e-05, 0]}
  - name: l_upper_arm_link
    parent: l_shoulder_roll_link
    joint: l_upper_arm_yaw
    origin: {xyz: [-0.023, 0, -0.0935], rpy: [0, 0, 1.5707513]}
    inertial: {pos: [0.0009891, 0, -0.0297051], mass: 0.285277,
               inertia: [0.0001467, 0.0001622, 0.0001363, 0, 1.2e-06, 0]}
  - name: l_elbow_link
    parent: l_upper_arm_link
    joint: l_elbow
    origin: {xyz: [-0.0005, 0, -0.034]}
    inertial: {pos: [0.0030579, 0, -0.055614], mass: 0.28309,
               inertia: [0.000276, 0.0003344, 0.0001742, 0, -2.75e-05, 0]}
    collision: [{group: body, size: [0.05, 0.05, 0.05], pos: [0, 0, -0.067]}]
  - name: l_hand_link
    parent: l_elbow_link
    joint: l_wrist_yaw
    origin: {xyz: [0.00075, 0, -0.0935]}
    inertial: {pos: [0, 0, -0.0275477], mass: 0.0564393, inertia: [2.85e-05, 2.85e-05, 6.3e-06, 0, 0, 0]}
    sites: {l_hand_site: [0, 0, -0.05]}

  - name: r_shoulder_pitch_link
    parent: torso
    joint: r_shoulder_pitch
    origin: {xyz: [0.028589, -0.12114, 0.0077]}
    inertial: {pos: [0.0008423, -0.032655, 1.71e-05], mass: 0.31428,
               inertia: [0.0001801, 0.0001495, 0.0001989, 2.6e-06, 0, -2.0e-07]}
  - name: r_shoulder_roll_link
    parent: r_shoulder_pitch_link
    joint: r_shoulder_roll
    origin: {xyz: [0.02325, -0.04, 0]}
    inertial: {pos: [-0.0206921, 0, -0.0556139], mass: 0.2830876,
               inertia: [0.000276, 0.0003344, 0.0001742, 0, -2.75e-05, 0]}
  - name: r_upper_arm_link
    parent: r_shoulder_roll_link
    joint: r_upper_arm_yaw
    origin: {xyz: [-0.023, 0, -0.0935], rpy: [0, 0, 1.5707513]}
    inertial: {pos: [0.0009891, 0, -0.0297051], mass: 0.285277,
               inertia: [0.0001467, 0.0001622, 0.0001363, 0, 1.2e-06, 0]}
  - name: r_elbow_link
    parent: r_upper_arm_link
    joint: r_elbow
    origin: {xyz: [-0.0005, 0, -0.034]}
    inertial: {pos: [0.0030579, 0, -0.0556139], mass: 0.2830876,
               inertia: [0.000276, 0.0003344, 0.0001742, 0, -2.75e-05, 0]}
    collision: [{group: body, size: [0.05, 0.05, 0.05], pos: [0, 0, -0.067]}]
  - name: r_hand_link
    parent: r_elbow_link
    joint: r_wrist_yaw
    origin: {xyz: [0.00075, 0, -0.0935]}
    inertial: {pos: [0, 0, -0.0275477], mass: 0.0564393, inertia: [2.85e-05, 2.85e-05, 6.3e-06, 0, 0, 0]}
    sites: {r_hand_site: [0, 0, -0.05]}
