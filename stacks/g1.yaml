# Unitree G1: feet held, centre of mass and hands, posture; joint and velocity limits.
robot: ../robots/g1.yaml

stack:
  - [LeftFoot, RightFoot]
  - [Com, LeftHand, RightHand, TorsoOrientation]
  - [Postural]

constraints: [JointLimits, VelocityLimits]

LeftFoot: {type: Cartesian, distal_link: left_ankle_roll_link, lambda: 0.1}
RightFoot: {type: Cartesian, distal_link: right_ankle_roll_link, lambda: 0.1}

Com:
  type: Com
  lambda: 0.05
  weight: 10.0

LeftHand: {type: Cartesian, distal_link: left_rubber_hand, lambda: 0.05, indices: [0, 1, 2]}
RightHand: {type: Cartesian, distal_link: right_rubber_hand, lambda: 0.05, indices: [0, 1, 2]}

TorsoOrientation:
  type: Cartesian
  distal_link: torso_link
  indices: [3, 4, 5]
  lambda: 0.05
  weight: 0.5

Postural:
  type: Postural
  lambda: 0.01

JointLimits: {type: JointLimits}
VelocityLimits: {type: VelocityLimits, bound_scaling: 0.5}

targets:
  Com: {position_offset: [0.0, 0.0, -0.05], time: 2.0}
  LeftHand: {position_offset: [0.15, 0.0, 0.15], time: 2.0}
  RightHand: {position_offset: [0.15, 0.0, 0.15], time: 2.0}
