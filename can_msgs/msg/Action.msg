# An action of the cascade at one control step, published by one CAN module.
#
# The base module publishes a_0 ~ pi_0(. | s_0). Attribute module i reads the upstream action
# a_{i-1} of the same step and publishes
#   a_i = a_{i-1} + weight * compensation        (compensation = a^c_i, weight = w_i)
# sim_node applies the action it receives on its action topic (the last module's a_n).
#
# Units: the robot's actuator units (N for slide actuators, N*m for hinges), before clipping
# to the actuator limits, which the simulator applies.
#
# Invariants:
# - len(action) == the robot's action size (point_mass 2, articulated 5)
# - base module: compensation is empty and weight == 1.0
# - attribute module: len(compensation) == len(action)
# - sampled == false: action is the policy's mean and log_prob is 0.0
# - every float is finite
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).

std_msgs/Header header      # stamp: the step's time (see above); frame_id '' (not spatial)
uint32 episode              # as RobotState.episode of the state this answers
uint64 step                 # as RobotState.step of the state this answers
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch
int64 state_stamp_ns        # stamp_ns of the RobotState this answers (for latency)

string module               # name of the module that produced it, e.g. 'point_mass_obstacle'
string instance             # attribute instance it serves, '' for the base module
uint8 depth                 # position in the cascade: 0 for the base, i for module i

float64[] action            # a_i
float64[] compensation      # a^c_i (raw network output), empty for the base
float64 weight              # w_i, 1.0 for the base
bool sampled                # true when the output was sampled from the Gaussian (explore)
float64 log_prob            # log-probability of the sampled output under the module's policy
