# G1 standing on the torque controller (`controller: acceleration`; at run time
# `load_controller("acceleration", stack)` swaps it in).
# CartesI/O acceleration-plugin names: the soles' wrenches are unknowns next to q̈
# (DynamicFeasibility), each within its friction cone and with its centre of pressure inside
# the sole (the rectangle of the MuJoCo model's four contact spheres), twisting no more than
# the sole's friction holds; torques within the URDF efforts.
#   level 0: the soles held where they are: zero acceleration, damped (no stiff pull against
#            the floor's compliance)
#   level 1: the centre of mass over the feet and the pelvis upright, weighed against a soft
#            posture and the smallest wrenches that do the job. The posture shares the level
#            (TSID's structure): strictly below, it could not stop the null-space motions the
#            level above starts, and a centre of mass asked for more than the soles can give
#            was made up by whipping the torso round until the solves failed.
robot: ../robots/g1.yaml
controller: acceleration

stack:
  - [LeftFoot, RightFoot]
  - [Com, Waist, Postural, LeftForce, RightForce]

constraints: [Dynamics, LeftCone, RightCone, LeftCop, RightCop, LeftTwist, RightTwist,
              TorqueLimits, JointLimits, VelocityLimits]

solver_options:
  back_end: daqp   # 1.2 ms a tick against PIQP's 2.2 (the same solution)

LeftFoot: &foot
  type: Cartesian
  distal_link: left_sole
  lambda: 1.0e-6   # K_p = lambda / dt² = 1 /s²
  lambda2: 0.01    # K_d = lambda2 / dt = 10 /s
RightFoot: {<<: *foot, distal_link: right_sole}

Com:
  type: Com
  lambda: 1.0e-5   # K_p = 10 /s²: compliant, a push moves the body instead of tipping it
  lambda2: 0.004   # K_d = 4 /s

Waist:
  type: Cartesian
  distal_link: pelvis
  indices: [3, 4, 5]
  lambda: 0.002

Postural:
  type: Postural
  lambda: 1.0e-5   # K_p = 10 /s²
  weight: 1.0e-3

LeftForce: &force
  type: Force
  link: left_sole
  weight: 1.0e-6
RightForce: {<<: *force, link: right_sole}

Dynamics:
  type: DynamicFeasibility
  contacts: [left_sole, right_sole]

LeftCone: &cone
  type: FrictionCone
  link: left_sole
  friction_coeff: 0.8
  local: true
RightCone: {<<: *cone, link: right_sole}

LeftCop: &cop
  type: CoP
  link: left_sole
  x_limits: [-0.05, 0.12]
  y_limits: [-0.025, 0.025]
RightCop: {<<: *cop, link: right_sole}

LeftTwist: &twist   # without it an unloaded foot could spin the robot about z
  type: NormalTorque
  link: left_sole
  x_limits: [-0.05, 0.12]
  y_limits: [-0.025, 0.025]
  friction_coeff: 0.8
RightTwist: {<<: *twist, link: right_sole}

TorqueLimits:
  type: TorqueLimits

JointLimits:
  type: JointLimits
  margin: 0.02   # rad: a torque-driven joint tracks with errors; MuJoCo's limit is a wall

VelocityLimits:
  type: VelocityLimits
