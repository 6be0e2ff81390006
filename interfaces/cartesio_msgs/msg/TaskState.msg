# One task at one tick. Poses are in the task's base link (world for Com).
string name
string type               # Cartesian, Com, Postural, Gaze, Subtask, ...
bool active
float64 task_lambda       # the task gain ("lambda")
float64[] weight          # per selected row
float64[] error           # selected rows of the task error
string base_link
string distal_link
string control_mode       # position | velocity | disabled
string state              # online | reaching
bool has_pose             # pose, reference and velocity_reference are meaningful
geometry_msgs/Pose pose
geometry_msgs/Pose reference
geometry_msgs/Twist velocity_reference
string[] posture_names    # Postural: reference posture by joint name
float64[] posture_reference
