# Panda reach: the tool frame at top priority, a posture below; joint and velocity limits.
robot: ../robots/panda.yaml

stack:
  - [EndEffector]
  - [Postural]

constraints: [JointLimits, VelocityLimits]

EndEffector:
  type: Cartesian
  distal_link: panda_hand_tcp
  base_link: panda_link0
  lambda: 0.05

Postural:
  type: Postural
  lambda: 0.01

JointLimits:
  type: JointLimits

VelocityLimits:
  type: VelocityLimits
  bound_scaling: 0.5

targets:
  EndEffector: {position_offset: [0.10, 0.10, -0.15], time: 2.0}
