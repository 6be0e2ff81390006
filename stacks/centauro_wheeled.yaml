# CENTAURO wheeled motion: the stack of the `wheeled` controller (the paper's "Centauro
# Wheeled Motion"), loaded at run time by behaviours such as behaviors/pick_box.py.
#   constraints: pure rolling without side slip at every wheel (the wheel spin joints are
#                IK variables), joint position and velocity limits
#   level 0: the waist (pelvis) pose w.r.t. the world, the wheel positions w.r.t. the waist
#            (support polygon), the ankle-yaw steering, both hands w.r.t. the waist
#   level 1: steering axes kept vertical (ankle roll/pitch w.r.t. the world)
#   level 2: posture (not of the steering and wheel joints: those follow the motion)
# The waist moves only as the wheels roll: a waist yaw reference turns the robot on the spot.
robot: ../robots/centauro.yaml

stack:
  - [Waist, Wheel1, Wheel2, Wheel3, Wheel4, Steering1, Steering2, Steering3, Steering4,
     LeftArm, RightArm]
  - [Ankle1, Ankle2, Ankle3, Ankle4]
  - [Postural]

constraints: [Rolling1, Rolling2, Rolling3, Rolling4, JointLimits, VelocityLimits]

solver_options:
  regularization: 1.0e-6
  back_end: daqp

Waist:
  type: Cartesian
  distal_link: pelvis
  lambda: 0.05

Wheel1: &wheel_position
  type: Cartesian
  distal_link: wheel_1
  base_link: pelvis
  indices: [0, 1, 2]
  lambda: 0.1
  weight: 10.0
  disabled_joints: [ankle_yaw_1, j_wheel_1]
Wheel2: {<<: *wheel_position, distal_link: wheel_2, disabled_joints: [ankle_yaw_2, j_wheel_2]}
Wheel3: {<<: *wheel_position, distal_link: wheel_3, disabled_joints: [ankle_yaw_3, j_wheel_3]}
Wheel4: {<<: *wheel_position, distal_link: wheel_4, disabled_joints: [ankle_yaw_4, j_wheel_4]}

Steering1: &steering
  type: CentauroSteering
  wheel_name: wheel_1
  lambda: 0.1
  max_steering_speed: 2.0
  deadzone: 0.01
Steering2: {<<: *steering, wheel_name: wheel_2}
Steering3: {<<: *steering, wheel_name: wheel_3}
Steering4: {<<: *steering, wheel_name: wheel_4}

Rolling1: &rolling
  type: WheelRolling
  wheel_name: wheel_1
  wheel_radius: 0.124
Rolling2: {<<: *rolling, wheel_name: wheel_2}
Rolling3: {<<: *rolling, wheel_name: wheel_3}
Rolling4: {<<: *rolling, wheel_name: wheel_4}

LeftArm:
  type: Cartesian
  distal_link: arm1_8
  base_link: pelvis
  lambda: 0.1

RightArm:
  type: Cartesian
  distal_link: arm2_8
  base_link: pelvis
  lambda: 0.1

Ankle1: &ankle
  type: Cartesian
  distal_link: ankle1_1
  indices: [3, 4]
  lambda: 0.02
Ankle2: {<<: *ankle, distal_link: ankle1_2}
Ankle3: {<<: *ankle, distal_link: ankle1_3}
Ankle4: {<<: *ankle, distal_link: ankle1_4}

Postural:
  type: Postural
  lambda: 0.01
  disabled_joints: [ankle_yaw_1, ankle_yaw_2, ankle_yaw_3, ankle_yaw_4,
                    j_wheel_1, j_wheel_2, j_wheel_3, j_wheel_4]

JointLimits:
  type: JointLimits

VelocityLimits:
  type: VelocityLimits
  bound_scaling: 0.5
