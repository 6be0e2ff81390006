# CENTAURO whole-body stack (CartesI/O problem-description format).
#   level 0: the four wheels held in the world (contact frames, 6-D each)
#   level 1: both hands, pelvis orientation and CoM xy, traded off by weight
#   level 2: posture
# with joint position and velocity limits as bounds.
robot: ../robots/centauro.yaml

stack:
  - [Wheel1, Wheel2, Wheel3, Wheel4]
  - [LeftArm, RightArm, PelvisOrientation, ComXY]
  - [Postural]

constraints: [JointLimits, VelocityLimits]

solver_options:
  regularization: 1.0e-6
  back_end: piqp

defaults: &wheel
  type: Cartesian
  lambda: 0.1

Wheel1: {<<: *wheel, distal_link: contact_1}
Wheel2: {<<: *wheel, distal_link: contact_2}
Wheel3: {<<: *wheel, distal_link: contact_3}
Wheel4: {<<: *wheel, distal_link: contact_4}

LeftArm:
  type: Cartesian
  distal_link: arm1_8
  lambda: 0.05

RightArm:
  type: Cartesian
  distal_link: arm2_8
  lambda: 0.05

PelvisOrientation:
  type: Cartesian
  distal_link: pelvis
  indices: [3, 4, 5]
  lambda: 0.05
  weight: 0.5

ComXY:
  type: Com
  indices: [0, 1]
  lambda: 0.05
  weight: 0.1

Postural:
  type: Postural
  lambda: 0.01

JointLimits:
  type: JointLimits

VelocityLimits:
  type: VelocityLimits
  bound_scaling: 0.5

# cartesio's own key: references applied by `cartesio run` (CartesI/O ignores it).
# Both hands 15 cm lower and 5 cm towards the middle each (10 cm closer together).
targets:
  LeftArm: {position_offset: [0.0, -0.05, -0.15], time: 2.0}
  RightArm: {position_offset: [0.0, 0.05, -0.15], time: 2.0}
