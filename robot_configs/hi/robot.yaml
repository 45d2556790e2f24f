# The HighTorque Hi humanoid, in the configuration of the paper: 14 joints driven by the policy
# (12 leg joints + 2 shoulder pitches), the waist and the other arm joints held at a fixed pose.
#
# This file is the single source of truth for joint order, CAN ids, limits, gains and the default pose.
# hi.xml (MuJoCo) and hi.urdf (Pinocchio) are generated from it plus kinematics.yaml:
#     python -m hiwalk.description robot_configs/hi
# Units: rad, rad/s, Nm, Nm/rad, Nm s/rad, kg, m.

name: hi
kinematics: kinematics.yaml
mjcf: hi.xml
urdf: hi.urdf

control:
  policy_rate_hz: 50          # the deploy loop and the policy step
  physics_timestep: 0.005     # hi.xml's timestep; PD runs at this rate in simulation, as on the motors
  realtime_priority: 40       # the deploy loop's SCHED_FIFO priority (1..98; 0: none; docs/deploy.md, "Real time")

links:
  base: pelvis                # the floating-base root
  imu: torso
  feet: [l_foot_link, r_foot_link]
  hands: [l_hand_link, r_hand_link]
  knees: [l_knee_link, r_knee_link]

imu:
  source: yesense             # yesense (the real robot, USB serial) | can (the mock's IMU frames)
  device: /dev/ttyUSB0
  baud: 460800

can:
  firmware: hightorque-v0.3.3 # the protocol table the motors speak (docs/hal.md); the start-up probe refuses a
                              # motor that reports older firmware, another model or HighTorque's older protocol
  fd: true                    # this table needs CAN-FD
  bitrate: 1000000
  data_bitrate: 5000000
  ports: [can0, can1, can2, can3]
  command_timeout_ms: 100     # the motors brake when no command arrives for this long (safe: 20..200)

# What the operator allows the robot to be asked for: vx, vy (m/s, base frame), wz (rad/s). A policy trained on a
# wider range is refused; every command is clamped to these and to the policy's trained ranges.
command_limits:
  lin_vel_x: [-0.5, 0.8]
  lin_vel_y: [-0.4, 0.4]
  ang_vel_z: [-1.0, 1.0]

# Optional: the network digests (sha256, as hiwalk-deploy prints them) of the only policies this robot may run;
# any other file is refused. Left out: any policy that fits this description.
# policy_digests: [<64 hex digits>]

motor_models:
  "5047_36": {torque_limit: 60.0, velocity_limit: 50.0, armature: 0.01, damping: 0.1, frictionloss: 0.0}
  "4438_32": {torque_limit: 24.0, velocity_limit: 40.0, armature: 0.01, damping: 0.1, frictionloss: 0.0}
  "4538":    {torque_limit: 17.0, velocity_limit: 44.0, armature: 0.01, damping: 0.1, frictionloss: 0.0}

# The two motors of each ankle drive pitch and roll through a parallel linkage, mapped linearly:
# q_pitch = (m_a + m_b) / 2, q_roll = (m_a - m_b) / 2. The pitch joint's motor is m_a, the roll joint's m_b.
parallel_ankles:
  - {pitch: l_ankle_pitch, roll: l_ankle_roll}
  - {pitch: r_ankle_pitch, roll: r_ankle_roll}

# Joint order here is the MuJoCo / URDF tree order. policy_index gives the action order.
joints:
  - {name: l_hip_pitch, role: policy, policy_index: 0, axis: [0, 1, 0], position_limits: [-1.6, 1.6],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: -0.25, kp: 60.0, kd: 1.5,
     motor: {port: can0, id: 1, model: "5047_36", direction: 1, zero_offset: 0.0}}
  - {name: l_hip_roll, role: policy, policy_index: 1, axis: [1, 0, 0], position_limits: [-0.25, 0.6],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 45.0, kd: 1.5,
     motor: {port: can0, id: 2, model: "5047_36", direction: 1, zero_offset: 0.0}}
  - {name: l_hip_yaw, role: policy, policy_index: 2, axis: [0, 0, 1], position_limits: [-1.2, 1.2],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 45.0, kd: 1.5,
     motor: {port: can0, id: 3, model: "5047_36", direction: -1, zero_offset: 0.0}}
  - {name: l_knee, role: policy, policy_index: 3, axis: [0, 1, 0], position_limits: [0.0, 2.23],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.5, kp: 60.0, kd: 1.5,
     motor: {port: can0, id: 4, model: "5047_36", direction: -1, zero_offset: 0.0}}
  - {name: l_ankle_pitch, role: policy, policy_index: 4, axis: [0, 1, 0], position_limits: [-1.0, 0.75],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: -0.25, kp: 60.0, kd: 1.0,
     motor: {port: can0, id: 5, model: "4438_32", direction: 1, zero_offset: 0.0}}
  - {name: l_ankle_roll, role: policy, policy_index: 5, axis: [1, 0, 0], position_limits: [-0.8, 0.8],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 60.0, kd: 1.0,
     motor: {port: can0, id: 6, model: "4438_32", direction: -1, zero_offset: 0.0}}
  - {name: r_hip_pitch, role: policy, policy_index: 6, axis: [0, 1, 0], position_limits: [-1.6, 1.6],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: -0.25, kp: 60.0, kd: 1.5,
     motor: {port: can1, id: 1, model: "5047_36", direction: -1, zero_offset: 0.0}}
  - {name: r_hip_roll, role: policy, policy_index: 7, axis: [1, 0, 0], position_limits: [-0.6, 0.25],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 45.0, kd: 1.5,
     motor: {port: can1, id: 2, model: "5047_36", direction: 1, zero_offset: 0.0}}
  - {name: r_hip_yaw, role: policy, policy_index: 8, axis: [0, 0, 1], position_limits: [-1.2, 1.2],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 45.0, kd: 1.5,
     motor: {port: can1, id: 3, model: "5047_36", direction: -1, zero_offset: 0.0}}
  - {name: r_knee, role: policy, policy_index: 9, axis: [0, 1, 0], position_limits: [0.0, 2.23],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.5, kp: 60.0, kd: 1.5,
     motor: {port: can1, id: 4, model: "5047_36", direction: 1, zero_offset: 0.0}}
  - {name: r_ankle_pitch, role: policy, policy_index: 10, axis: [0, 1, 0], position_limits: [-1.0, 0.75],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: -0.25, kp: 60.0, kd: 1.0,
     motor: {port: can1, id: 5, model: "4438_32", direction: 1, zero_offset: 0.0}}
  - {name: r_ankle_roll, role: policy, policy_index: 11, axis: [1, 0, 0], position_limits: [-0.8, 0.8],
     velocity_limit: 20.0, effort_limit: 24.0, default_position: 0.0, kp: 60.0, kd: 1.0,
     motor: {port: can1, id: 6, model: "4438_32", direction: -1, zero_offset: 0.0}}
  - {name: waist_yaw, role: held, axis: [0, 0, 1], position_limits: [-0.5, 0.5],
     velocity_limit: 10.0, effort_limit: 24.0, default_position: 0.0, kp: 30.0, kd: 1.0,
     motor: {port: can2, id: 1, model: "5047_36", direction: 1, zero_offset: 0.0}}
  - {name: l_shoulder_pitch, role: policy, policy_index: 12, axis: [0, 1, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 15.0, effort_limit: 17.0, default_position: 0.0, kp: 10.0, kd: 0.3,
     motor: {port: can2, id: 2, model: "4538", direction: 1, zero_offset: 0.0}}
  - {name: l_shoulder_roll, role: held, axis: [1, 0, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: 0.1, kp: 10.0, kd: 0.3,
     motor: {port: can2, id: 3, model: "4538", direction: 1, zero_offset: 0.0}}
  - {name: l_upper_arm_yaw, role: held, axis: [0, 0, 1], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: 0.0, kp: 5.0, kd: 0.2,
     motor: {port: can2, id: 4, model: "4538", direction: 1, zero_offset: 0.0}}
  - {name: l_elbow, role: held, axis: [1, 0, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: -0.3, kp: 5.0, kd: 0.2,
     motor: {port: can2, id: 5, model: "4538", direction: 1, zero_offset: 0.0}}
  - {name: l_wrist_yaw, role: held, axis: [0, 0, 1], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: 0.0, kp: 2.0, kd: 0.1,
     motor: {port: can2, id: 6, model: "4538", direction: 1, zero_offset: 0.0}}
  - {name: r_shoulder_pitch, role: policy, policy_index: 13, axis: [0, 1, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 15.0, effort_limit: 17.0, default_position: 0.0, kp: 10.0, kd: 0.3,
     motor: {port: can3, id: 1, model: "4538", direction: -1, zero_offset: 0.0}}
  - {name: r_shoulder_roll, role: held, axis: [1, 0, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: -0.1, kp: 10.0, kd: 0.3,
     motor: {port: can3, id: 2, model: "4538", direction: -1, zero_offset: 0.0}}
  - {name: r_upper_arm_yaw, role: held, axis: [0, 0, 1], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: 0.0, kp: 5.0, kd: 0.2,
     motor: {port: can3, id: 3, model: "4538", direction: -1, zero_offset: 0.0}}
  - {name: r_elbow, role: held, axis: [1, 0, 0], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: -0.3, kp: 5.0, kd: 0.2,
     motor: {port: can3, id: 4, model: "4538", direction: -1, zero_offset: 0.0}}
  - {name: r_wrist_yaw, role: held, axis: [0, 0, 1], position_limits: [-3.14, 3.14],
     velocity_limit: 10.0, effort_limit: 17.0, default_position: 0.0, kp: 2.0, kd: 0.1,
     motor: {port: can3, id: 5, model: "4538", direction: -1, zero_offset: 0.0}}

# Where a deploy session ends (docs/deploy.md, "Ending a session"): a crouch, reached slowly under PD and held
# until the operator releases the robot, lower than the default pose so that the robot is easier to support and
# a release drops it from less height. Joints not named rest at their default position.
rest_pose: {l_hip_pitch: -0.6, l_knee: 1.2, l_ankle_pitch: -0.6, r_hip_pitch: -0.6, r_knee: 1.2, r_ankle_pitch: -0.6}

# While PD holds the robot on its feet without the policy (a ramp back from walking, standing, sitting down, at
# rest), each ankle's pitch and roll target leans into the base's tilt: k_angle x tilt + k_rate x tilt rate (IMU),
# at most max_offset_rad (docs/deploy.md, "Ending a session", measured on the mock). Leave it out for PD alone.
stance_balance: {k_angle: 0.5, k_rate: 0.02, max_offset_rad: 0.15}
