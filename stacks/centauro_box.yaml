# CENTAURO picking a box from the ground (the paper's Section IV-B), IK controller stack.
#   constraints: the front wheels roll without slipping (their spin joints are IK variables)
#   level 0: the four wheel contact frames held in the world (6-D each); the front wheels
#            kept upright and facing forward. The behaviour's first step switches the front
#            wheels' 6-D holds off: they roll as the front knees move, then hold again.
#   level 1: both hands (6-D, orientation weighted low), pelvis orientation, CoM xy
#   level 2: posture
# with joint position and velocity limits as bounds. The box lies on the ground in front.
robot: ../robots/centauro.yaml

stack:
  - [Wheel1, Wheel2, Wheel3, Wheel4, Upright1, Upright2]
  - [LeftArm, RightArm, Pelvis, ComXY]
  - [Postural]

constraints: [Rolling1, Rolling2, JointLimits, VelocityLimits]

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
# Roll and yaw (world axes) of the front wheels: upright, facing forward, free to roll.
Upright1: {type: Cartesian, distal_link: wheel_1, indices: [3, 5], lambda: 0.1}
Upright2: {type: Cartesian, distal_link: wheel_2, indices: [3, 5], lambda: 0.1}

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

Rolling1: &rolling
  type: WheelRolling
  wheel_name: wheel_1
  wheel_radius: 0.124
  include_z_axis: true    # the contact point neither slides nor leaves the ground
Rolling2: {<<: *rolling, wheel_name: wheel_2}

Postural:
  type: Postural
  lambda: 0.02
  # The front wheels' spin follows their rolling; the front knees' references count most.
  disabled_joints: [j_wheel_1, j_wheel_2]
  weight: {knee_pitch_1: 10.0, knee_pitch_2: 10.0}

JointLimits:
  type: JointLimits

VelocityLimits:
  type: VelocityLimits
  bound_scaling: 0.5

# A 4 kg box standing on the ground in front of the robot (MuJoCo scene object).
scene:
  - {name: box, type: box, size: [0.30, 0.30, 0.50], mass: 4.0, friction: 1.2,
     pose: [0.55, 0.0, 0.25], rgba: [0.85, 0.55, 0.25, 1.0]}
