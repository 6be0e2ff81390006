# A task's error (selected rows) at one tick.
std_msgs/Header header
float64[] error
float64 norm
