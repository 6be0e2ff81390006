# CENTAURO picking a box from the ground (the paper's Section IV-B), IK controller stack.
#   level 0: the four wheel contact frames held in the world (6-D each)
#   level 1: both hands (6-D, orientation weighted low), pelvis orientation, CoM xy
#   level 2: posture
# with joint position and velocity limits as bounds. The box lies on the ground in front.
robot: ../robots/centauro.yaml

stack:
  - [Wheel1, Wheel2, Wheel3, Wheel4]
  - [LeftArm, RightArm, Pelvis, ComXY]
  - [Postural]

constraints: [JointLimits, VelocityLimits]

solver_options:
  regularization: 1.0e-6
  back_end: daqp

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
  lambda: 0.1
  weight: [1.0, 1.0, 1.0, 0.3, 0.3, 0.3]

RightArm:
  type: Cartesian
  distal_link: arm2_8
  lambda: 0.1
  weight: [1.0, 1.0, 1.0, 0.3, 0.3, 0.3]

Pelvis:
  type: Cartesian
  distal_link: pelvis
  indices: [3, 4, 5]
  lambda: 0.1
  weight: 0.5

ComXY:
  type: Com
  indices: [0, 1]
  lambda: 0.05
  weight: 0.1

Postural:
  type: Postural
  lambda: 0.02

JointLimits:
  type: JointLimits

VelocityLimits:
  type: VelocityLimits
  bound_scaling: 0.5

# A 4 kg box standing on the ground in front of the robot (MuJoCo scene object).
scene:
  - {name: box, type: box, size: [0.30, 0.30, 0.50], mass: 4.0, friction: 1.2,
     pose: [0.55, 0.0, 0.25], rgba: [0.85, 0.55, 0.25, 1.0]}
