# Timing of one control tick (wall clock).
std_msgs/Header header
uint64 tick
float64 period                  # seconds since the previous recorded tick ended, per tick
float64 compute                 # seconds the tick computed
float64 nominal_period          # the control period
