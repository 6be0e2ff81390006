# CENTAURO: 39-joint wheeled-legged quadruped with a humanoid upper body (IIT).
name: centauro
urdf: package://example-robot-data/robots/centauro_description/urdf/centauro.urdf
srdf: package://example-robot-data/robots/centauro_description/srdf/centauro.srdf
floating_base: true
home: homing_nominal
continuous_joints: [j_wheel_1, j_wheel_2, j_wheel_3, j_wheel_4]
ground_frames: [contact_1, contact_2, contact_3, contact_4]
mujoco:
  timestep: 0.001
  integrator: implicitfast
  armature: 0.05
  joint_damping: 0.5
  default_gains: {kp: 300, kv: 10}
  gains:
    - {joints: ["hip_.*", "knee_pitch_.*", "ankle_pitch_.*"], kp: 3000, kv: 60}
    - {joints: ["ankle_yaw_.*"], kp: 500, kv: 10}
    - {joints: ["torso_yaw", "j_arm._[1-4]"], kp: 1000, kv: 30}
  wheel_joints: ["j_wheel_[1-4]"]
  wheel_kv: 30
  wheel_radius: 0.124
  wheel_width: 0.03
  contact: {friction: [1.0, 0.005, 0.0001], solref: [0.02, 1.0], condim: 3}
  cone: elliptic
  impratio: 10
  collision:
    default: primitive
    self_collision: false
    links: [{links: ["wheel_[1-4]", "ball[12]"], mode: mesh}]
  wrist_sensors: [ball1, ball2]
  imu_link: imu_link
  gravity_feedforward: ["j_arm.*", "torso_yaw"]
