# State of the time-varying speed limit attribute at one control step.
#
# The limit L(t) bounds the largest joint speed v_max = max_j |qdot_j| (for the articulated
# robot over the four hinges and the base slide; for the point mass its two slide joints).
# The step's reward term is -0.3 * max(v_max - L(t), 0).
#
# Units: m/s or rad/s, as the joints they bound. Invariants: limit > 0; finite.
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).

std_msgs/Header header      # stamp: the step's time (see above); frame_id '' (not spatial)
string instance             # attribute instance name, e.g. 'speed_limit_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

float64 limit               # L(t) at this step
float64 v_max               # the largest joint speed at this step
