# State of one moving circular obstacle attribute instance at one control step.
#
# One topic per obstacle instance (sim_node publishes obstacle_0, obstacle_1, ...). The
# obstacle module's state space S_i is the robot state plus (center, velocity, radius) of its
# own instance; it never sees the target.
#
# Units: metres, seconds. Invariants: radius > 0; every float is finite.
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).
#
# Frame 'world': MuJoCo's world frame, x and y span the plane the robot moves in, z up, m.

std_msgs/Header header      # stamp: the step's time (see above); frame_id 'world'
string instance             # attribute instance name, e.g. 'obstacle_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

float64[2] center           # world (x, y) of the obstacle's centre, m
float64[2] velocity         # (v_x, v_y), m/s
float64 radius              # m
bool in_contact             # true when the robot touches the obstacle at this step
