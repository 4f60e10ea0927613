# Reward terms and episode flags of one control step, published by sim_node.
#
# Published after the action of step k was applied: it describes the transition from the
# state of step k to the state of step k + 1, and carries step k's index.
#
# Invariants:
# - len(terms) == len(rewards); total == sum(rewards)
# - terms[0] == 'reach' (the base attribute), then one term per add-on attribute instance,
#   named by the instance ('obstacle_0', 'obstacle_1', 'door_0', 'speed_limit_0', 'force_0')
# - terminated and truncated are never both true; success implies terminated
# - 0 <= random_level <= 1
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).

std_msgs/Header header      # stamp: the step's time (see above); frame_id '' (not spatial)
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch
float64 sim_time            # simulated time after the step, s

string[] terms              # reward term names
float64[] rewards           # reward of each term at this step
float64 total               # sum of rewards

bool terminated             # the episode ended in a terminal state (the target was reached)
bool truncated              # the episode hit its time limit (bootstrap from the value)
bool success                # the task's success condition held at the end of this step
float64 random_level        # curriculum random level the episode's initial state was drawn at

float64[] applied_action    # the action integrated at this step, after clipping
bool fallback               # true when the fallback action was applied at this step
string fallback_reason      # why: 'timeout', 'rejected: ...'; '' when fallback is false
