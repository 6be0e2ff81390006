# Unitree G1 box pick and hand-over (the CartesI/O paper's first experiment), IK stack.
#   level 0: both feet held in the world (6-D)
#   level 1: CoM (its reference shifted by the stabilizer), both hands (6-D, orientation
#            weighted low; base link `world`, switched to `torso_link` at run time by
#            behaviors/handover.py), torso orientation (its yaw turns the box to the side),
#            pelvis orientation (keeps the turn in the waist, not in the hips)
#   level 2: posture
# with joint position and velocity limits as bounds. A 3 kg box on a low table in front.
robot: ../robots/g1.yaml

stack:
  - [LeftFoot, RightFoot]
  - [Com, LeftHand, RightHand, TorsoOrientation, PelvisOrientation]
  - [Postural]

constraints: [JointLimits, VelocityLimits]

solver_options:
  regularization: 1.0e-6
  back_end: daqp

LeftFoot: {type: Cartesian, distal_link: left_ankle_roll_link, lambda: 0.1}
RightFoot: {type: Cartesian, distal_link: right_ankle_roll_link, lambda: 0.1}

Com:
  type: Com
  lambda: 0.05
  weight: 1.0

# The hands hold the box with their palm pads (robots/g1.yaml, contact_pads).
LeftHand:
  type: Cartesian
  distal_link: left_rubber_hand
  lambda: 0.1
  weight: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2]

RightHand:
  type: Cartesian
  distal_link: right_rubber_hand
  lambda: 0.1
  weight: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2]

TorsoOrientation:
  type: Cartesian
  distal_link: torso_link
  indices: [3, 4, 5]
  lambda: 0.1
  weight: 0.5

PelvisOrientation:
  type: Cartesian
  distal_link: pelvis
  indices: [3, 4, 5]
  lambda: 0.1
  weight: 0.5

Postural:
  type: Postural
  lambda: 0.02

JointLimits: {type: JointLimits}
VelocityLimits: {type: VelocityLimits, bound_scaling: 0.5}

feedback:
  - type: Stabilizer
    name: stabilizer
    feet:
      - {link: left_ankle_roll_link, sole_depth: 0.035}
      - {link: right_ankle_roll_link, sole_depth: 0.035}
    com_task: Com
    gain: 2.0
    leak: 0.2
    washout: 1.0
    max_offset: 0.04
    enabled: true

# A low table (top 0.55 m, below the hips) with a 3 kg box on it, within the arms' reach in front of G1.
scene:
  - {name: table, type: table, size: [0.30, 0.60, 0.55], friction: 1.0, fixed: true,
     pose: [0.36, 0.0, 0.0], rgba: [0.55, 0.40, 0.25, 1.0]}
  - {name: box, type: box, size: [0.16, 0.26, 0.22], mass: 3.0, friction: 1.5,
     pose: [0.25, 0.0, 0.66], rgba: [0.85, 0.55, 0.25, 1.0]}
