# State of one moving circular obstacle attribute instance at one control step.
#
# One topic per obstacle instance (sim_node publishes obstacle_0, obstacle_1, ...). The
# obstacle module's state space S_i is the robot state plus (center, velocity, radius) of its
# own instance; it never sees the target.
#
# Units: metres, seconds. Invariants: radius > 0; every float is finite.

string instance             # attribute instance name, e.g. 'obstacle_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

float64[2] center           # world (x, y) of the obstacle's centre, m
float64[2] velocity         # (v_x, v_y), m/s
float64 radius              # m
bool in_contact             # true when the robot touches the obstacle at this step
