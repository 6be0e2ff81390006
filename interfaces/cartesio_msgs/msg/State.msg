# The controller's state at one tick (a cartesio runtime Snapshot).
std_msgs/Header header    # stamp: wall-clock time of publication
uint64 tick
float64 time              # control time, s
string controller
string[] joint_names      # actuated joints, velocity order
float64[] q               # full configuration (nq, floating base first)
float64[] v               # joint velocities (nv)
geometry_msgs/Point com
TaskState[] tasks
string solver_status
float64 compute_time      # s
