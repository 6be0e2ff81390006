# Liveness and loop timing of a cartesio server (published at a few Hz).
std_msgs/Header header
uint64 tick
float64 time              # control time, s
string controller
string solver_status
float64 rate              # nominal loop rate, Hz
float64 period_mean       # s, over the recent window
float64 period_max        # s, the longest period in the window (a stall shows here)
float64 jitter_rms        # s, RMS of |period - nominal|
float64 jitter_p99        # s, p99 of |period - nominal|
float64 compute_p50       # s
float64 compute_p99       # s
float64 compute_max       # s
uint64 overruns           # ticks whose compute time exceeded the period
uint64 dropped_snapshots  # snapshots the ROS side could not keep up with
uint64 rejected_commands  # malformed or failed commands since start
uint64 position_limit_violations  # ticks x joints beyond their position limits
uint64 velocity_limit_violations  # ticks x joints beyond their velocity limits
uint64 faults             # failures inside the loop it survived (a task held, a module off)
string last_fault         # the last of them, with where it happened
string[] safety           # what each acting safety rule does (collision, singularity, joint-limit margin); empty: none acts
