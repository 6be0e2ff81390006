# A task's settings (also ROS 2 parameters "<task>.<property>" of the server node).
string name
string type
bool active
float64 task_lambda
float64[] weight
int32 size
string base_link
string distal_link
string control_mode
string state
