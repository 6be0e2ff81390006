# One task at one tick: the same type on the live /cartesian/state topic and in bags.
# Poses are in base_link (world for Com), which header.frame_id repeats.
std_msgs/Header header    # stamp: control time in bags, publication time on topics
string name
string type               # Cartesian, Com, Postural, Gaze, Subtask, ...
string base_link
string distal_link
bool active
string control_mode       # position | velocity | disabled
string state              # online | reaching
float64 task_lambda       # the task gain ("lambda")
float64[] weight          # per selected row
float64[] error           # selected rows of the task error
bool has_pose             # pose, reference and velocity_reference are meaningful
geometry_msgs/Pose reference
geometry_msgs/Pose pose
geometry_msgs/Twist velocity_reference
string[] posture_names    # Postural: reference posture by joint name (topics only; bags
float64[] posture_reference  # record the joints in /joint_states)
float64[] force_reference # Interaction, Force: the wrench reference [f, tau] in world axes
                          # (6 numbers); empty for the other types
