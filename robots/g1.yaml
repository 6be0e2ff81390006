# Unitree G1 humanoid, 29 joints. example-robot-data ships no SRDF: robots/g1.srdf is ours.
name: g1
urdf: package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf
srdf: g1.srdf
floating_base: true
home: home
ground_frames: [left_sole, right_sole]
# The soles, 35 mm below the ankle roll links: on the floor in the model as in MuJoCo.
frames:
  left_sole: {parent: left_ankle_roll_link, xyz: [0.0, 0.0, -0.035]}
  right_sole: {parent: right_ankle_roll_link, xyz: [0.0, 0.0, -0.035]}
mujoco:
  timestep: 0.001
  armature: 0.01
  default_gains: {kp: 100, kv: 3}
  gains:
    - {joints: [".*_hip_.*", ".*_knee_joint"], kp: 500, kv: 15}
    - {joints: [".*_ankle_.*"], kp: 300, kv: 10}
    - {joints: ["waist_.*"], kp: 400, kv: 15}
    - {joints: [".*_shoulder_.*", ".*_elbow_joint"], kp: 500, kv: 10}
    - {joints: [".*_wrist_.*"], kp: 150, kv: 3}
  # The arm servos add the model's gravity torque (the hands do not sag under their weight).
  gravity_feedforward: [".*_shoulder_.*", ".*_elbow_joint", ".*_wrist_.*"]
  contact: {friction: [1.0, 0.005, 0.0001], condim: 3}
  cone: elliptic
  impratio: 10
  collision:
    default: primitive
    self_collision: false
    links: [{links: [".*_ankle_roll_link", ".*_wrist_.*_link"], mode: mesh}]
  # The rubber hands have no collision geometry in the URDF: a box pad per hand, the hull of
  # its mesh (mitten), gives the palm a flat face to hold objects by friction.
  contact_pads:
    - {link: left_rubber_hand, shape: box, size: [0.066, 0.0335, 0.053], pos: [0.066, -0.0145, 0.010]}
    - {link: right_rubber_hand, shape: box, size: [0.066, 0.0335, 0.053], pos: [0.066, 0.0145, 0.010]}
  foot_sensors: [left_ankle_roll_link, right_ankle_roll_link]
  wrist_sensors: [left_wrist_yaw_link, right_wrist_yaw_link]
  imu_link: imu_in_pelvis
