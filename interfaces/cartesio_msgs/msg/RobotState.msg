# The controller's state after a tick, besides the joints (see /joint_states).
std_msgs/Header header
uint64 tick
string controller
string solver_status
bool floating_base
geometry_msgs/Pose base         # floating base in the world (identity on a fixed base)
geometry_msgs/Twist base_twist  # in the base frame (VIRTUALJOINT_1..6)
geometry_msgs/Point com
