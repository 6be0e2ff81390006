# Franka Emika Panda, 7-joint arm (fingers locked).
name: panda
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
srdf: package://example-robot-data/robots/panda_description/srdf/panda.srdf
floating_base: false
home: default
exclude_joints: [panda_finger_joint1, panda_finger_joint2]
mujoco:
  timestep: 0.001
  armature: 0.1
  gravity_compensation: true
  default_gains: {kp: 2000, kv: 200}
  gains:
    - {joints: ["panda_joint[1-4]"], kp: 4500, kv: 450}
    - {joints: ["panda_finger_joint[12]"], kp: 1000, kv: 50}
  collision: {default: mesh, self_collision: false}
  wrist_sensors: [panda_hand]
