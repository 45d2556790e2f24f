# What a viewer draws of the Hi: primitive shapes of the links' size, for rendering only (hiwalk/visuals.py).
# Not part of the description a policy is bound to; `python -m hiwalk.description` generates these into hi.xml
# as geoms that neither collide nor weigh anything. Sizes follow HighTorque's model data (the link boxes of its
# MJCF, the joint offsets of kinematics.yaml); the head, which the model leaves out, is drawn on the torso.
#
# Shapes are in the link's frame (m): box {size (full edges), pos}, sphere {radius, pos},
# capsule / cylinder {radius, fromto: [x1, y1, z1, x2, y2, z2]}. Motors are cylinders along their joint's axis.
# Colours: the left side warm, the right side blue, so that an arm swinging against its leg can be told apart.

colors:
  left: [0.90, 0.45, 0.20, 1]
  right: [0.20, 0.50, 0.90, 1]
  body: [0.82, 0.83, 0.86, 1]
  motor: [0.22, 0.23, 0.26, 1]

links:
  pelvis:
    - {type: box, size: [0.09, 0.11, 0.09], pos: [0, 0, -0.05], color: body}
    - {type: cylinder, radius: 0.035, fromto: [-0.0286, 0.0016, 0.0, -0.0286, 0.0016, 0.03], color: motor}

  l_hip_pitch_link:
    - {type: cylinder, radius: 0.032, fromto: [0, 0.005, 0, 0, 0.06, 0], color: motor}
  l_hip_roll_link:
    - {type: cylinder, radius: 0.03, fromto: [-0.03, 0, 0, 0.03, 0, 0], color: motor}
    - {type: capsule, radius: 0.034, fromto: [-0.027, 0, -0.035, -0.027, 0, -0.11], color: left}
  l_hip_yaw_link:
    - {type: cylinder, radius: 0.03, fromto: [0, 0, 0, 0, 0, -0.05], color: motor}
  l_knee_link:
    - {type: cylinder, radius: 0.034, fromto: [0, -0.033, 0, 0, 0.033, 0], color: motor}
    - {type: capsule, radius: 0.03, fromto: [0, 0, -0.035, 0, 0.003, -0.175], color: left}
  l_ankle_pitch_link:
    - {type: cylinder, radius: 0.018, fromto: [0, -0.025, 0, 0, 0.025, 0], color: motor}
  l_foot_link:
    - {type: box, size: [0.175, 0.08, 0.02], pos: [0.0025, 0, -0.02], color: left}

  r_hip_pitch_link:
    - {type: cylinder, radius: 0.032, fromto: [0, -0.005, 0, 0, -0.06, 0], color: motor}
  r_hip_roll_link:
    - {type: cylinder, radius: 0.03, fromto: [-0.03, 0, 0, 0.03, 0, 0], color: motor}
    - {type: capsule, radius: 0.034, fromto: [-0.027, 0, -0.035, -0.027, 0, -0.11], color: right}
  r_hip_yaw_link:
    - {type: cylinder, radius: 0.03, fromto: [0, 0, 0, 0, 0, -0.05], color: motor}
  r_knee_link:
    - {type: cylinder, radius: 0.034, fromto: [0, -0.033, 0, 0, 0.033, 0], color: motor}
    - {type: capsule, radius: 0.03, fromto: [0, 0, -0.035, 0, -0.003, -0.175], color: right}
  r_ankle_pitch_link:
    - {type: cylinder, radius: 0.018, fromto: [0, -0.025, 0, 0, 0.025, 0], color: motor}
  r_foot_link:
    - {type: box, size: [0.175, 0.08, 0.02], pos: [0.0025, 0, -0.02], color: right}

  torso:
    - {type: box, size: [0.12, 0.2, 0.28], pos: [0.03, 0, -0.07], color: body}
    - {type: cylinder, radius: 0.022, fromto: [0.03, 0, 0.07, 0.03, 0, 0.1], color: motor}
    - {type: sphere, radius: 0.065, pos: [0.035, 0, 0.155], color: body}
    - {type: box, size: [0.02, 0.09, 0.035], pos: [0.095, 0, 0.16], color: motor}   # the face: where it looks

  l_shoulder_pitch_link:
    - {type: cylinder, radius: 0.03, fromto: [0, -0.015, 0, 0, 0.065, 0], color: motor}
  l_shoulder_roll_link:
    - {type: capsule, radius: 0.027, fromto: [-0.023, 0, -0.025, -0.023, 0, -0.09], color: left}
  l_upper_arm_link:
    - {type: cylinder, radius: 0.025, fromto: [0, 0, 0, 0, 0, -0.03], color: motor}
  l_elbow_link:
    - {type: cylinder, radius: 0.026, fromto: [-0.028, 0, 0, 0.028, 0, 0], color: motor}
    - {type: capsule, radius: 0.024, fromto: [0, 0, -0.03, 0.0008, 0, -0.09], color: left}
  l_hand_link:
    - {type: box, size: [0.03, 0.05, 0.07], pos: [0, 0, -0.04], color: body}

  r_shoulder_pitch_link:
    - {type: cylinder, radius: 0.03, fromto: [0, 0.015, 0, 0, -0.065, 0], color: motor}
  r_shoulder_roll_link:
    - {type: capsule, radius: 0.027, fromto: [-0.023, 0, -0.025, -0.023, 0, -0.09], color: right}
  r_upper_arm_link:
    - {type: cylinder, radius: 0.025, fromto: [0, 0, 0, 0, 0, -0.03], color: motor}
  r_elbow_link:
    - {type: cylinder, radius: 0.026, fromto: [-0.028, 0, 0, 0.028, 0, 0], color: motor}
    - {type: capsule, radius: 0.024, fromto: [0, 0, -0.03, 0.0008, 0, -0.09], color: right}
  r_hand_link:
    - {type: box, size: [0.03, 0.05, 0.07], pos: [0, 0, -0.04], color: body}
