# Simulated contact forces summed per body pair: body1 exerts force[i] on body2 (world, N).
std_msgs/Header header
string[] body1
string[] body2
geometry_msgs/Vector3[] force
