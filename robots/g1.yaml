# Unitree G1 humanoid, 29 joints. example-robot-data ships no SRDF: robots/g1.srdf is ours.
name: g1
urdf: package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf
srdf: g1.srdf
floating_base: true
home: home
ground_frames: [left_ankle_roll_link, right_ankle_roll_link]
mujoco:
  timestep: 0.001
  armature: 0.01
  default_gains: {kp: 100, kv: 3}
  gains:
    - {joints: [".*_hip_.*", ".*_knee_joint"], kp: 500, kv: 15}
    - {joints: [".*_ankle_.*"], kp: 300, kv: 10}
    - {joints: ["waist_.*"], kp: 400, kv: 15}
    - {joints: [".*_wrist_.*"], kp: 30, kv: 1}
  contact: {friction: [1.0, 0.005, 0.0001], condim: 3}
  collision:
    default: primitive
    self_collision: false
    links: [{links: [".*_ankle_roll_link"], mode: mesh}]
  foot_sensors: [left_ankle_roll_link, right_ankle_roll_link]
  wrist_sensors: [left_wrist_yaw_link, right_wrist_yaw_link]
  imu_link: imu_in_pelvis
